//! Classification metrics: AUROC, AUPRC, accuracy, Brier score, bootstrap intervals.
