"""Image retrieval: the ranking of database images, its ground truth, its metrics.

``ranking`` (the database ranked for each query; the oracle and random bounds), ``relevance``
(ground-truth relevance: covisibility, pose proximity), ``precision_recall`` (P@k, R@k). The
descriptors that are ranked are in ``locbench.global_descriptors`` (the trained ones in its
``training``).
"""
