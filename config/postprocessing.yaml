# More post-processed rankings (issue 27) than the default's three (an RRF fusion, a diverse top
# k and a rerank, defined in config/config.yaml): an adaptive top k, the other fusion operators,
# a fusion of three, a diverse top k at a finer pose scale, and re-rankings with R2D2 and of
# DenseVLAD. They read their bases' ranking files (a rerank also its base's Task 2 query
# matches), so every task, metric, table and figure takes them as any descriptor, and changing a
# base reruns what is made of it and nothing else:
#   snakemake all --cores 2 --configfile config/postprocessing.yaml
run: postprocessing   # its tables and figures: results/runs/postprocessing/

descriptors:
  # NetVLAD's ranking with a k of each query's own: it keeps the images scoring at least 0.7
  # times its top score, at least 3 (the schema's defaults). At a nominal k every task reads a
  # query's top min(k, its k); its pairs are NetVLAD's, so nothing is matched for it.
  netvlad-adaptive: {kind: adaptive, of: [netvlad], ratio: 0.7, min_k: 3}
  # The mean and the max of NetVLAD's and DenseVLAD's min-max-normalised top-K scores.
  netvlad-densevlad-mean: {kind: fusion, of: [netvlad, densevlad], operator: mean}
  netvlad-densevlad-max: {kind: fusion, of: [netvlad, densevlad], operator: max}
  # Reciprocal rank fusion of three: the two and GeM.
  netvlad-densevlad-gem-rrf: {kind: fusion, of: [netvlad, densevlad, gem], operator: rrf}
  # The default's diverse entry spreads the images 10 m / 45 degrees apart, which hurt Task 2a
  # (README, Findings); this one calls only images within 3 m and 20 degrees redundant.
  netvlad-diverse-3m: {kind: diverse, of: [netvlad], lambda: 0.5, candidates: 50,
                       distance_m: 3.0, angle_deg: 20.0}
  # NetVLAD's top 20 re-ordered by R2D2's inliers, and DenseVLAD's by SIFT's.
  netvlad-rerank-r2d2: {kind: rerank, of: [netvlad], feature: r2d2, candidates: 20,
                        verification: ransac}
  densevlad-rerank: {kind: rerank, of: [densevlad], feature: sift, candidates: 20,
                     verification: ransac}

grid:
  # The default grid, these appended at the end (they rerun no job of the others); they have
  # no vectors, so Task 1 runs them with EWB only, as the bounds.
  descriptors: [densevlad, gem, netvlad, netvlad-loc, oracle, random,
                netvlad-densevlad-rrf, netvlad-diverse, netvlad-rerank, netvlad-adaptive,
                netvlad-densevlad-mean, netvlad-densevlad-max, netvlad-densevlad-gem-rrf,
                netvlad-diverse-3m, netvlad-rerank-r2d2, densevlad-rerank]
