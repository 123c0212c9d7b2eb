"""Local PCA compression (LPCA, SortCluster-LPCA, SortMeans++); installed as pyclrender.compression."""
from .classify import classify, classify_brute, classify_sortcluster, resolve_labels
from .lpca import LPCA, NotFittedError, check_array
from .objective import normalised, normalisers, objective_raw
from .seeding import (initial_partition, kmeans_plusplus, kmeans_plusplus_sorted, sort_means,
                      sort_means_assign)
from .synthetic import make_subspace_data

__all__ = ["LPCA", "NotFittedError", "check_array", "classify", "classify_brute",
           "classify_sortcluster", "resolve_labels", "objective_raw", "normalisers", "normalised",
           "initial_partition", "kmeans_plusplus", "kmeans_plusplus_sorted", "sort_means",
           "sort_means_assign", "make_subspace_data"]
