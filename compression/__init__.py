"""Local PCA compression (LPCA, SortCluster-LPCA, SortMeans++); installed as pyclrender.compression."""
