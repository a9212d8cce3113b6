//! PhysioNet 2012 data: reading, tensorisation, folds, HDF5 cache and batches.
