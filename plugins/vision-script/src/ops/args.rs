//! Script values to the operators' Rust arguments ([`Arg`]) and their results back
//! ([`IntoScript`]): the only place an operator's arguments are checked for type, so every
//! operator words a wrong argument the same way (`depth_at(u, v) must be a number, found a
//! string`).

use super::{MAX_RADIUS_PX, OpError, OpResult, Pixel, Shape};
use crate::values::{Blob, MaskVal};
use rhai::{Array, Dynamic, FLOAT, INT, ImmutableString};
use std::sync::Arc;
use trex_vision::Mask;

/// An operator argument, converted from what the script passed.
pub(crate) trait Arg: Sized {
    /// What Rhai hands over. `Dynamic` lets the conversion check the type and name the
    /// operator in its error; a concrete type makes Rhai match overloads by type (a call
    /// with anything else is then "no overload", as for `color_mask(3)` or `1 & m`).
    type Raw: rhai::Variant + Clone;

    /// Converts `raw`; errors name the call as `what` (e.g. `depth_mask(z_min, z_max)`).
    fn from_raw(raw: Self::Raw, what: &str) -> OpResult<Self>;
}

/// How a value's type reads in a message.
pub(crate) fn describe(x: &Dynamic) -> String {
    if x.is_unit() {
        "() (nothing: largest() of no blobs, nearest() of none and depth_at() without a \
         reading give ())"
            .to_string()
    } else if x.is::<MaskVal>() {
        "a mask".into()
    } else if x.is::<Blob>() {
        "a blob".into()
    } else if x.is_int() {
        "an int".into()
    } else if x.is_float() {
        "a float".into()
    } else if x.is_string() {
        "a string".into()
    } else if x.is_array() {
        "an array".into()
    } else if x.is_map() {
        "a map".into()
    } else if x.is_bool() {
        "a bool".into()
    } else {
        format!("a {}", x.type_name())
    }
}

fn number(x: &Dynamic, what: &str) -> OpResult<f64> {
    if let Ok(f) = x.as_float() {
        Ok(f)
    } else if let Ok(i) = x.as_int() {
        Ok(i as f64)
    } else {
        Err(OpError::new(format!(
            "{what} must be a number, found {}",
            describe(x)
        )))
    }
}

fn finite(x: &Dynamic, what: &str) -> OpResult<f64> {
    let n = number(x, what)?;
    if n.is_finite() {
        Ok(n)
    } else {
        Err(OpError::new(format!("{what} must be finite, found {n}")))
    }
}

/// A finite number (an int or a float).
impl Arg for f64 {
    type Raw = Dynamic;
    fn from_raw(raw: Dynamic, what: &str) -> OpResult<f64> {
        finite(&raw, what)
    }
}

/// A number that may be infinite (an area bound: `filter_area(b, 0, 1.0 / 0.0)`).
pub(crate) struct Number(pub f64);

impl Arg for Number {
    type Raw = Dynamic;
    fn from_raw(raw: Dynamic, what: &str) -> OpResult<Number> {
        number(&raw, what).map(Number)
    }
}

/// A morphology radius: a whole number of pixels in `0..=MAX_RADIUS_PX`.
pub(crate) struct Radius(pub u32);

impl Arg for Radius {
    type Raw = Dynamic;
    fn from_raw(raw: Dynamic, what: &str) -> OpResult<Radius> {
        let r = number(&raw, what)?;
        if !(0.0..=MAX_RADIUS_PX as f64).contains(&r) || r.fract() != 0.0 {
            return Err(OpError::new(format!(
                "{what} must be a whole number of pixels in 0..={MAX_RADIUS_PX}, found {r}"
            )));
        }
        Ok(Radius(r as u32))
    }
}

/// The smallest blob `components(m, min_px)` keeps: at least 1 (a fraction rounds down).
pub(crate) struct MinPx(pub usize);

impl Arg for MinPx {
    type Raw = Dynamic;
    fn from_raw(raw: Dynamic, what: &str) -> OpResult<MinPx> {
        let n = number(&raw, what)?;
        if !(n >= 1.0 && n.is_finite()) {
            return Err(OpError::new(format!(
                "{what}: min_px must be ≥ 1, found {n}"
            )));
        }
        Ok(MinPx(n as usize))
    }
}

/// The band of `top_face(m, band_m)`, 0 to 0.5 metres. Its messages always name the
/// two-argument form, whatever `what` the call passes: that call names its mask argument
/// `top_face(m)`, like the one-argument form.
pub(crate) struct TopBand(pub f64);

impl Arg for TopBand {
    type Raw = Dynamic;
    fn from_raw(raw: Dynamic, _what: &str) -> OpResult<TopBand> {
        let what = "top_face(m, band_m)";
        let band = finite(&raw, what)?;
        if !(0.0..=0.5).contains(&band) {
            return Err(OpError::new(format!(
                "{what}: band_m must be in 0..=0.5 metres, found {band}"
            )));
        }
        Ok(TopBand(band))
    }
}

/// A mask or a blob: everything that takes a mask takes a blob too.
impl Arg for Shape {
    type Raw = Dynamic;
    fn from_raw(raw: Dynamic, what: &str) -> OpResult<Shape> {
        if let Some(m) = raw.clone().try_cast::<MaskVal>() {
            Ok(Shape::Mask(m.0))
        } else if let Some(b) = raw.clone().try_cast::<Blob>() {
            Ok(Shape::Blob(b.0))
        } else {
            Err(OpError::new(format!(
                "{what} must be a mask or a blob, found {}",
                describe(&raw)
            )))
        }
    }
}

/// An array of blobs.
impl Arg for Vec<Blob> {
    type Raw = Dynamic;
    fn from_raw(raw: Dynamic, what: &str) -> OpResult<Vec<Blob>> {
        let Some(items) = raw.clone().try_cast::<Array>() else {
            return Err(OpError::new(format!(
                "{what} must be an array of blobs (from components), found {}",
                describe(&raw)
            )));
        };
        items
            .into_iter()
            .enumerate()
            .map(|(i, item)| {
                item.clone().try_cast::<Blob>().ok_or_else(|| {
                    OpError::new(format!(
                        "{what}[{i}] must be a blob, found {}",
                        describe(&item)
                    ))
                })
            })
            .collect()
    }
}

/// A pixel `[u, v]` of finite numbers.
impl Arg for Pixel {
    type Raw = Dynamic;
    fn from_raw(raw: Dynamic, what: &str) -> OpResult<Pixel> {
        let bad = || {
            OpError::new(format!(
                "{what} must be a pixel [u, v], found {}",
                describe(&raw)
            ))
        };
        let items = raw.clone().try_cast::<Array>().ok_or_else(bad)?;
        if items.len() != 2 {
            return Err(bad());
        }
        Ok((
            finite(&items[0], &format!("{what}[0]"))?,
            finite(&items[1], &format!("{what}[1]"))?,
        ))
    }
}

/// A string; Rhai matches it by type (`color_mask(3)` finds no overload).
impl Arg for String {
    type Raw = ImmutableString;
    fn from_raw(raw: ImmutableString, _what: &str) -> OpResult<String> {
        Ok(raw.to_string())
    }
}

/// Exactly a mask, matched by Rhai (the operators `&`, `|`, `-`, `!`).
impl Arg for MaskVal {
    type Raw = MaskVal;
    fn from_raw(raw: MaskVal, _what: &str) -> OpResult<MaskVal> {
        Ok(raw)
    }
}

/// Exactly a blob, matched by Rhai (the operators `&`, `|`, `-`, `!`).
impl Arg for Blob {
    type Raw = Blob;
    fn from_raw(raw: Blob, _what: &str) -> OpResult<Blob> {
        Ok(raw)
    }
}

impl From<MaskVal> for Shape {
    fn from(m: MaskVal) -> Shape {
        Shape::Mask(m.0)
    }
}

impl From<Blob> for Shape {
    fn from(b: Blob) -> Shape {
        Shape::Blob(b.0)
    }
}

/// An operator's result as a script value.
pub(crate) trait IntoScript {
    fn into_script(self) -> Dynamic;
}

impl IntoScript for Mask {
    fn into_script(self) -> Dynamic {
        Dynamic::from(MaskVal(Arc::new(self)))
    }
}

impl IntoScript for Vec<Blob> {
    fn into_script(self) -> Dynamic {
        Dynamic::from_array(self.into_iter().map(Dynamic::from).collect())
    }
}

/// `()` for none.
impl IntoScript for Option<Blob> {
    fn into_script(self) -> Dynamic {
        self.map_or(Dynamic::UNIT, Dynamic::from)
    }
}

/// `[u, v]`, floats.
impl IntoScript for Pixel {
    fn into_script(self) -> Dynamic {
        Dynamic::from_array(vec![
            Dynamic::from_float(self.0),
            Dynamic::from_float(self.1),
        ])
    }
}

/// `[[u0, v0], [u1, v1]]`.
impl IntoScript for [Pixel; 2] {
    fn into_script(self) -> Dynamic {
        Dynamic::from_array(self.into_iter().map(IntoScript::into_script).collect())
    }
}

/// Ints: `[u_min, v_min, u_max, v_max]`, `[width, height]`.
impl<const N: usize> IntoScript for [u32; N] {
    fn into_script(self) -> Dynamic {
        Dynamic::from_array(
            self.iter()
                .map(|&x| Dynamic::from_int(INT::from(x)))
                .collect(),
        )
    }
}

/// Ints: `[r, g, b]`.
impl<const N: usize> IntoScript for [u8; N] {
    fn into_script(self) -> Dynamic {
        self.map(u32::from).into_script()
    }
}

/// A count (an area in pixels).
impl IntoScript for usize {
    fn into_script(self) -> Dynamic {
        Dynamic::from_int(self as INT)
    }
}

impl IntoScript for FLOAT {
    fn into_script(self) -> Dynamic {
        Dynamic::from_float(self)
    }
}

/// `()` for none.
impl IntoScript for Option<FLOAT> {
    fn into_script(self) -> Dynamic {
        self.map_or(Dynamic::UNIT, Dynamic::from_float)
    }
}

impl IntoScript for String {
    fn into_script(self) -> Dynamic {
        Dynamic::from(self)
    }
}

/// An array of strings.
impl IntoScript for Vec<String> {
    fn into_script(self) -> Dynamic {
        Dynamic::from_array(self.into_iter().map(Dynamic::from).collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn error<T: Arg<Raw = Dynamic>>(x: Dynamic, what: &str) -> String {
        match T::from_raw(x, what) {
            Ok(_) => panic!("converted"),
            Err(e) => e.to_string(),
        }
    }

    #[test]
    fn wrong_arguments_name_the_call_and_what_was_found() {
        assert_eq!(f64::from_raw(Dynamic::from_int(3), "f(x)").ok(), Some(3.0));
        assert_eq!(
            error::<f64>(Dynamic::from("a"), "f(x)"),
            "f(x) must be a number, found a string"
        );
        assert_eq!(
            error::<f64>(Dynamic::from_float(f64::INFINITY), "f(x)"),
            "f(x) must be finite, found inf"
        );
        assert!(Number::from_raw(Dynamic::from_float(f64::INFINITY), "f(x)").is_ok());
        assert_eq!(
            error::<Radius>(Dynamic::from_float(1.5), "open_mask(m, r)"),
            "open_mask(m, r) must be a whole number of pixels in 0..=20, found 1.5"
        );
        assert_eq!(
            error::<MinPx>(Dynamic::from_int(0), "components(m, min_px)"),
            "components(m, min_px): min_px must be ≥ 1, found 0"
        );
        assert_eq!(
            error::<TopBand>(Dynamic::from_float(0.9), "top_face(m)"),
            "top_face(m, band_m): band_m must be in 0..=0.5 metres, found 0.9"
        );
        assert_eq!(
            error::<Shape>(Dynamic::UNIT, "area(m)"),
            "area(m) must be a mask or a blob, found () (nothing: largest() of no blobs, \
             nearest() of none and depth_at() without a reading give ())"
        );
        assert_eq!(
            error::<Vec<Blob>>(
                Dynamic::from_array(vec![Dynamic::from_int(1)]),
                "largest(blobs)"
            ),
            "largest(blobs)[0] must be a blob, found an int"
        );
        let pixel = |u: Dynamic| Dynamic::from_array(vec![u, Dynamic::from_int(2)]);
        assert_eq!(
            Pixel::from_raw(pixel(Dynamic::from_int(1)), "p").ok(),
            Some((1.0, 2.0))
        );
        assert_eq!(
            error::<Pixel>(pixel(Dynamic::from("x")), "midpoint(p, q)"),
            "midpoint(p, q)[0] must be a number, found a string"
        );
        assert_eq!(
            error::<Pixel>(Dynamic::from_int(1), "midpoint(p, q)"),
            "midpoint(p, q) must be a pixel [u, v], found an int"
        );
    }

    #[test]
    fn results_become_script_values() {
        assert_eq!(
            [3u32, 4].into_script().into_typed_array::<INT>().ok(),
            Some(vec![3, 4])
        );
        assert_eq!(
            [255u8, 0, 7].into_script().into_typed_array::<INT>().ok(),
            Some(vec![255, 0, 7])
        );
        assert_eq!(
            (1.5, 2.0).into_script().into_typed_array::<FLOAT>().ok(),
            Some(vec![1.5, 2.0])
        );
        assert!(None::<Blob>.into_script().is_unit());
        assert!(None::<FLOAT>.into_script().is_unit());
        assert_eq!(12usize.into_script().as_int().ok(), Some(12));
        assert!("x".to_string().into_script().is_string());
        assert!(
            Mask::new(trex_plugin_api::Roi {
                x: 0,
                y: 0,
                width: 1,
                height: 1
            })
            .into_script()
            .is::<MaskVal>()
        );
    }
}
