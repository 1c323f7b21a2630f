# The trained descriptors fine-tuned on each evaluated dataset's own mapping images and poses
# (never its queries), beside the same descriptors trained on the training split only:
#
#   snakemake all --cores 2 --configfile config/fine_tune.yaml
#
# A fine-tuned entry continues from the model its twin trained on the training split
# (results/training/<name>/model.npz, the same bytes) for `fine_tune_epochs` epochs; its model
# is per dataset (results/<dataset>/training/<name>/model.npz) and its results stay apart
# under its own name. The run's tables and figures: results/runs/fine-tune/.
run: fine-tune
descriptors:
  netvlad-pr-ft: {kind: trained, objective: place-recognition, fine_tune: true}
  netvlad-loc-ft: {kind: trained, objective: localization, fine_tune: true}
grid:
  descriptors: [netvlad-pr, netvlad-pr-ft, netvlad-loc, netvlad-loc-ft, oracle, random]
