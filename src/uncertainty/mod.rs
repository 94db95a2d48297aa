//! The paper's noise model: Σ(r) prediction (Algorithm 2), Smith–Cheeseman
//! fusion (Algorithm 1), the certainty bound C* (Eq. 1) and the exact sphere
//! probability, the Monte Carlo noise simulator of §IV and the calibrated
//! largest-eigenvalue predictor β.
