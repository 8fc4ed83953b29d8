//! Integration tests of the clustering family (filled in by the k-means work).
