//! Value parsers for the command line: comma-separated tuples of finite numbers.

use nalgebra::Point2;

/// Parses `N` comma-separated finite numbers, e.g. `"-5,0"` or `"0.04,-0.015,0.01,0,0,0,1"`.
fn finite_tuple<const N: usize>(s: &str) -> Result<[f64; N], String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    if parts.len() != N {
        return Err(format!(
            "expected {N} comma-separated numbers, got {}",
            parts.len()
        ));
    }
    let mut out = [0.0; N];
    for (slot, part) in out.iter_mut().zip(&parts) {
        let v: f64 = part
            .parse()
            .map_err(|_| format!("`{part}` is not a number"))?;
        if !v.is_finite() {
            return Err(format!("`{part}` is not a finite number"));
        }
        *slot = v;
    }
    Ok(out)
}

/// A finite number.
pub fn finite(s: &str) -> Result<f64, String> {
    finite_tuple::<1>(s).map(|[v]| v)
}

/// A finite number that is not negative.
pub fn non_negative(s: &str) -> Result<f64, String> {
    let v = finite(s)?;
    if v < 0.0 {
        return Err(format!("{v} is negative"));
    }
    Ok(v)
}

/// A finite number above zero.
pub fn positive(s: &str) -> Result<f64, String> {
    let v = finite(s)?;
    if v <= 0.0 {
        return Err(format!("{v} is not positive"));
    }
    Ok(v)
}

/// A count of at least one, e.g. a fire's fewest points.
pub fn at_least_one(s: &str) -> Result<usize, String> {
    let n: usize = s
        .trim()
        .parse()
        .map_err(|_| format!("`{s}` is not a whole number"))?;
    if n == 0 {
        return Err("must be at least 1, got 0".to_owned());
    }
    Ok(n)
}

/// `X,Y` in metres.
pub fn xy(s: &str) -> Result<Point2<f64>, String> {
    finite_tuple::<2>(s).map(Point2::from)
}

/// `X,Y,Z` in metres.
pub fn xyz(s: &str) -> Result<(f64, f64, f64), String> {
    finite_tuple::<3>(s).map(|[x, y, z]| (x, y, z))
}

/// `X,Y,V`: a position and a positive value (a radius or a power).
pub fn xy_positive(s: &str) -> Result<(f64, f64, f64), String> {
    let [x, y, v] = finite_tuple::<3>(s)?;
    if v <= 0.0 {
        return Err(format!("the third value, {v}, must be positive"));
    }
    Ok((x, y, v))
}

/// `A,B` with both positive (a fire footprint).
pub fn pair_positive(s: &str) -> Result<(f64, f64), String> {
    let [a, b] = finite_tuple::<2>(s)?;
    if a <= 0.0 || b <= 0.0 {
        return Err(format!("both sides must be positive, got {a},{b}"));
    }
    Ok((a, b))
}

/// `TX,TY,TZ,QX,QY,QZ,QW`: a rigid transform, the quaternion as in ROS.
pub fn transform(s: &str) -> Result<[f64; 7], String> {
    let v = finite_tuple::<7>(s)?;
    let norm = (v[3] * v[3] + v[4] * v[4] + v[5] * v[5] + v[6] * v[6]).sqrt();
    if (norm - 1.0).abs() > 1e-3 {
        return Err(format!(
            "the quaternion QX,QY,QZ,QW has norm {norm}, expected 1"
        ));
    }
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tuples_parse_and_refuse_bad_numbers() {
        assert_eq!(xy("-5,0.5"), Ok(Point2::new(-5.0, 0.5)));
        assert_eq!(xy(" 1 , 2 "), Ok(Point2::new(1.0, 2.0)));
        assert!(xy("1").unwrap_err().contains("expected 2"));
        assert!(xy("1,nan").unwrap_err().contains("not a finite number"));
        assert!(xy("1,inf").is_err());
        assert!(xy("1,x").unwrap_err().contains("not a number"));
        assert!(xy_positive("1,2,0").is_err());
        assert_eq!(xyz("1,-2,0.5"), Ok((1.0, -2.0, 0.5)));
        assert!(xyz("1,2").is_err());
        assert!(positive("0").is_err());
        assert!(non_negative("-0.1").is_err());
        assert_eq!(at_least_one(" 20 "), Ok(20));
        assert!(at_least_one("0").unwrap_err().contains("at least 1"));
        assert!(
            at_least_one("-3")
                .unwrap_err()
                .contains("not a whole number")
        );
        assert!(
            at_least_one("2.5")
                .unwrap_err()
                .contains("not a whole number")
        );
        assert!(transform("0,0,0,0,0,0,1").is_ok());
        assert!(transform("0,0,0,0,0,0,2").unwrap_err().contains("norm"));
    }
}
