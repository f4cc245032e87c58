//! .trc marker files.
