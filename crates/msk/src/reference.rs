//! The tracked data of a problem: named columns sampled at times (usually the collocation
//! points' times, so that a lookup is exact). Goals add the columns they track.

use crate::MskError;

/// Columns over time; rows are stored per time for one lookup per collocation point.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Reference {
    times: Vec<f64>,
    names: Vec<String>,
    /// rows[k][c]: column c at times[k].
    rows: Vec<Vec<f64>>,
}

impl Reference {
    /// An empty reference over increasing `times`.
    pub fn new(times: Vec<f64>) -> Result<Self, MskError> {
        if times.is_empty() || times.iter().any(|t| !t.is_finite()) {
            return Err(MskError::Reference(
                "times must be finite and not empty".into(),
            ));
        }
        if times.windows(2).any(|w| w[1] <= w[0]) {
            return Err(MskError::Reference("times must increase".into()));
        }
        let rows = vec![Vec::new(); times.len()];
        Ok(Self {
            times,
            names: Vec::new(),
            rows,
        })
    }

    pub fn times(&self) -> &[f64] {
        &self.times
    }

    /// Adds (or returns the existing) column `name` with one value per time; its index.
    pub fn add_column(&mut self, name: &str, values: &[f64]) -> Result<usize, MskError> {
        if let Some(c) = self.column(name) {
            return Ok(c);
        }
        if values.len() != self.times.len() {
            return Err(MskError::Reference(format!(
                "column `{name}` has {} values for {} times",
                values.len(),
                self.times.len()
            )));
        }
        if let Some(k) = values.iter().position(|v| !v.is_finite()) {
            return Err(MskError::Reference(format!(
                "column `{name}` is not finite at t = {} s",
                self.times[k]
            )));
        }
        for (row, v) in self.rows.iter_mut().zip(values) {
            row.push(*v);
        }
        self.names.push(name.to_string());
        Ok(self.names.len() - 1)
    }

    pub fn column(&self, name: &str) -> Option<usize> {
        self.names.iter().position(|n| n == name)
    }

    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// Values of column `c` at every time.
    pub fn values(&self, c: usize) -> Vec<f64> {
        self.rows.iter().map(|r| r[c]).collect()
    }

    /// The row of the sample nearest to `t` (exact when `t` is one of the times).
    pub fn row_at(&self, t: f64) -> &[f64] {
        let k = self.times.partition_point(|&ti| ti < t);
        let k = if k == 0 {
            0
        } else if k >= self.times.len() {
            self.times.len() - 1
        } else if (self.times[k] - t).abs() < (t - self.times[k - 1]).abs() {
            k
        } else {
            k - 1
        };
        &self.rows[k]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_rows_and_bad_columns() {
        let mut r = Reference::new(vec![0.0, 0.1, 0.2]).unwrap();
        let a = r.add_column("a", &[1.0, 2.0, 3.0]).unwrap();
        let b = r.add_column("b", &[4.0, 5.0, 6.0]).unwrap();
        assert_eq!(r.add_column("a", &[9.0, 9.0, 9.0]).unwrap(), a);
        assert_eq!(r.row_at(0.1)[b], 5.0);
        assert_eq!(r.row_at(0.16)[a], 3.0);
        assert_eq!(r.row_at(-1.0)[a], 1.0);
        assert_eq!(r.row_at(7.0)[b], 6.0);
        let e = r.add_column("c", &[1.0, f64::NAN, 0.0]).unwrap_err();
        assert!(e.to_string().contains("`c`") && e.to_string().contains("0.1"));
        assert!(r.add_column("d", &[1.0]).is_err());
        assert!(Reference::new(vec![0.0, 0.0]).is_err());
    }
}
