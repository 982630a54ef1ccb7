//! Learning data: resampling runs to the model rate, windows, and train/test splits. Coming with issue 4.
