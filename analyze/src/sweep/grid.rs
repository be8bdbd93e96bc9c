//! The parameter grids of `meshwatch tune` and the settings they span.

/// One `--grid KEY=V1,V2,...` or `--grid KEY=A..B:STEP`.
#[derive(Clone, Debug, PartialEq)]
pub struct Grid {
    /// The mission key, `section.key`.
    pub key: String,
    /// Values as they go into `Mission::set`.
    pub values: Vec<String>,
}

impl Grid {
    /// Parses `KEY=V1,V2,...` or `KEY=A..B:STEP` (inclusive of B, within
    /// rounding).
    pub fn parse(text: &str) -> Result<Grid, String> {
        let (key, spec) = text
            .split_once('=')
            .ok_or_else(|| format!("--grid {text}: expected KEY=V1,V2,... or KEY=A..B:STEP"))?;
        let key = key.trim().to_string();
        if !key.contains('.') {
            return Err(format!(
                "--grid {text}: the key is section.key, e.g. detector.tau"
            ));
        }
        let spec = spec.trim();
        let values: Vec<String> =
            if let Some((range, step)) = spec.split_once(':').filter(|_| spec.contains("..")) {
                let (a, b) = range
                    .split_once("..")
                    .ok_or_else(|| format!("--grid {text}: a range is A..B:STEP"))?;
                let num = |s: &str| {
                    s.trim()
                        .parse::<f64>()
                        .map_err(|_| format!("--grid {text}: `{s}` is not a number"))
                };
                let (a, b, step) = (num(a)?, num(b)?, num(step)?);
                if step.is_nan() || step <= 0.0 || !a.is_finite() || !b.is_finite() || b < a {
                    return Err(format!("--grid {text}: need A <= B and STEP > 0"));
                }
                let n = ((b - a) / step + 1e-9).floor() as usize + 1;
                if n > 10_000 {
                    return Err(format!("--grid {text}: {n} values is too many"));
                }
                let integral = [a, step].iter().all(|v| v.fract() == 0.0);
                (0..n)
                    .map(|i| {
                        let v = a + step * i as f64;
                        if integral {
                            format!("{}", v as i64)
                        } else {
                            format!("{}", (v * 1e12).round() / 1e12)
                        }
                    })
                    .collect()
            } else {
                spec.split(',')
                    .map(|v| v.trim().to_string())
                    .filter(|v| !v.is_empty())
                    .collect()
            };
        if values.is_empty() {
            return Err(format!("--grid {text}: no values"));
        }
        Ok(Grid { key, values })
    }
}

/// The Cartesian product of grids: each setting a list of `key=value`.
pub fn settings(grids: &[Grid]) -> Vec<Vec<(String, String)>> {
    let mut out: Vec<Vec<(String, String)>> = vec![Vec::new()];
    for g in grids {
        let mut next = Vec::with_capacity(out.len() * g.values.len());
        for s in &out {
            for v in &g.values {
                let mut t = s.clone();
                t.push((g.key.clone(), v.clone()));
                next.push(t);
            }
        }
        out = next;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grids_parse_lists_and_ranges() {
        let g = Grid::parse("detector.tau=3,4,5").unwrap();
        assert_eq!(g.values, ["3", "4", "5"]);
        let g = Grid::parse("detector.ell=50..100:25").unwrap();
        assert_eq!(g.values, ["50", "75", "100"]);
        let g = Grid::parse("detector.alpha=0.1..0.3:0.1").unwrap();
        assert_eq!(g.values, ["0.1", "0.2", "0.3"]);
        assert!(Grid::parse("tau=3").is_err());
        assert!(Grid::parse("detector.ell=100..50:10").is_err());
    }

    #[test]
    fn settings_are_the_cartesian_product() {
        let grids = [
            Grid::parse("a.x=1,2").unwrap(),
            Grid::parse("b.y=3,4,5").unwrap(),
        ];
        let s = settings(&grids);
        assert_eq!(s.len(), 6);
        assert_eq!(
            s[0],
            [
                ("a.x".to_string(), "1".to_string()),
                ("b.y".to_string(), "3".to_string())
            ]
        );
        assert_eq!(
            s[5],
            [
                ("a.x".to_string(), "2".to_string()),
                ("b.y".to_string(), "5".to_string())
            ]
        );
    }
}
