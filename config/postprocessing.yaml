# Post-processed rankings as descriptors of the grid (issue 27): a fusion of two descriptors'
# rankings, a diverse top k of one, one's top 20 re-ranked by verified matches, and an adaptive
# top k of one, on the default scenes. They read their bases' ranking files (the rerank also its base's Task 2 query
# matches), so every task, metric, table and figure takes them as any descriptor, and changing a
# base reruns what is made of it and nothing else:
#   snakemake all --cores 2 --configfile config/postprocessing.yaml
run: postprocessing   # its tables and figures: results/runs/postprocessing/

descriptors:
  # Reciprocal rank fusion (k = 60) of NetVLAD's and DenseVLAD's top-K lists.
  netvlad-densevlad-rrf: {kind: fusion, of: [netvlad, densevlad], operator: rrf}
  # NetVLAD's top 50 re-ranked by maximal marginal relevance against the poses of the database
  # images already chosen (lambda 0.5; 10 m, 45 degrees: the schema's defaults).
  netvlad-diverse: {kind: diverse, of: [netvlad], lambda: 0.5, candidates: 50}
  # NetVLAD's top 20 (the grid's largest Task 2 k) re-ordered by the two-view RANSAC inliers
  # of the query with each, with SIFT: it reads NetVLAD's Task 2 query matches (sift), so no
  # pair is matched twice, and with NetVLAD listed before it, its own Task 2 pairs are
  # NetVLAD's and match_retrieval_pairs has none left to match for it.
  netvlad-rerank: {kind: rerank, of: [netvlad], feature: sift, candidates: 20,
                   verification: ransac}
  # NetVLAD's ranking with a k of each query's own: it keeps the images scoring at least 0.7
  # times its top score, at least 3 (the schema's defaults). At a nominal k every task reads a
  # query's top min(k, its k); its pairs are NetVLAD's, so nothing is matched for it.
  netvlad-adaptive: {kind: adaptive, of: [netvlad], ratio: 0.7, min_k: 3}

grid:
  # The default grid, the four appended at the end (they rerun no job of the others); they have
  # no vectors, so Task 1 runs them with EWB only, as the bounds.
  descriptors: [densevlad, densevlad-mono, gem, netvlad, netvlad-pr, netvlad-loc, oracle, random,
                netvlad-densevlad-rrf, netvlad-diverse, netvlad-rerank, netvlad-adaptive]
