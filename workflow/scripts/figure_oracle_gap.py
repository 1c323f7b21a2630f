"""Rule figure_oracle_gap: locbench.stages.figure_oracle_gap."""
from locbench.infra import logs
from locbench.stages import figure_oracle_gap

logs.setup(snakemake.log[0], snakemake.threads)
figure_oracle_gap(**snakemake.input, **snakemake.output, **snakemake.params)
