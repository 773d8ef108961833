# Clustering: the scattering clusterer, its reference, JSON and SVG I/O.
regionmem_test(test_clustering test_clustering.cpp)
regionmem_test(test_clustering_io test_clustering_io.cpp)
