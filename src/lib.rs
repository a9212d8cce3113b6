//! odegrud: GRU-D and neural-ODE classifiers for irregularly sampled, partially
//! observed clinical time series (PhysioNet 2012).
