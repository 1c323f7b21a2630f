"""Rules figure_task2a_<feature> and figure_task2b_<feature>: locbench.stages.figure_task2."""
from locbench.infra import logs
from locbench.stages import figure_task2

logs.setup(snakemake.log[0], snakemake.threads)
figure_task2(**snakemake.input, **snakemake.output, **snakemake.params)
