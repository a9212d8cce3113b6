//! Classifiers: GRU-D, GRU baselines, ODE-GRU-D, ODE-RNN, Latent ODE.
