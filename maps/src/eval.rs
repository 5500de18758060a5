//! Map-quality evaluation as the paper (after Yagfarov et al. 2018): threshold, thin,
//! align with 2D ICP, then ADNN, RMSE and the trajectory's ATE.
