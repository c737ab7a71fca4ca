//! The operators a vision script can call, registered into the sandboxed engine. `prelude.md`
//! documents every one for the VLM; keep the two in step (the tests call each documented
//! operator).

use crate::frame::ScriptFrame;
use crate::values::{Blob, BlobData, MaskVal, corners};
use rhai::{Array, Dynamic, EvalAltResult, FLOAT, INT, Position};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use trex_plugin_api::Roi;
use trex_vision::color::{self, HsvRange, NAMED_COLOURS};
use trex_vision::geometry;
use trex_vision::mask::{grow, intersect};
use trex_vision::{Connectivity, Labeling, Mask};

pub(crate) type Fallible<T> = Result<T, Box<EvalAltResult>>;

/// `components(mask)` leaves out blobs smaller than this: specks of noise, not objects.
pub const DEFAULT_MIN_BLOB_PX: usize = 10;
/// Morphology radii above this are a mistake (a 41×41 square erases most objects).
pub const MAX_RADIUS_PX: i64 = 20;
/// `top_face` keeps pixels within this many metres of the highest level.
pub const DEFAULT_TOP_BAND_M: f64 = 0.008;
/// The highest level is this quantile of the heights (not the maximum: stray pixels).
const TOP_QUANTILE: f64 = 0.95;

/// What the operators of one run share: the frame and the pixel-work budget.
pub(crate) struct Context {
    pub frame: Arc<ScriptFrame>,
    pub budget: Budget,
    pub max_array_size: usize,
}

/// Native operators cost one "operation" each in Rhai's count however many pixels they
/// touch; this budget counts the pixels, so a loop of full-frame operators stops too.
pub(crate) struct Budget {
    used: AtomicU64,
    pub max: u64,
    exceeded: AtomicBool,
}

impl Budget {
    pub fn new(max: u64) -> Self {
        Budget {
            used: AtomicU64::new(0),
            max,
            exceeded: AtomicBool::new(false),
        }
    }

    pub fn used(&self) -> u64 {
        self.used.load(Ordering::Relaxed)
    }

    pub fn exceeded(&self) -> bool {
        self.exceeded.load(Ordering::Relaxed)
    }

    fn charge(&self, pixels: u64) -> Fallible<()> {
        let used = self.used.fetch_add(pixels, Ordering::Relaxed) + pixels;
        if used > self.max {
            self.exceeded.store(true, Ordering::Relaxed);
            return Err(runtime_error(format!(
                "the pixel-work limit ({}) is used up",
                self.max
            )));
        }
        Ok(())
    }
}

pub(crate) fn runtime_error(message: impl Into<String>) -> Box<EvalAltResult> {
    EvalAltResult::ErrorRuntime(Dynamic::from(message.into()), Position::NONE).into()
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

fn number(x: &Dynamic, what: &str) -> Fallible<f64> {
    if let Ok(f) = x.as_float() {
        Ok(f)
    } else if let Ok(i) = x.as_int() {
        Ok(i as f64)
    } else {
        Err(runtime_error(format!(
            "{what} must be a number, found {}",
            describe(x)
        )))
    }
}

fn finite(x: &Dynamic, what: &str) -> Fallible<f64> {
    let n = number(x, what)?;
    if n.is_finite() {
        Ok(n)
    } else {
        Err(runtime_error(format!("{what} must be finite, found {n}")))
    }
}

/// A mask or a blob: everything that takes a mask takes a blob too.
enum Shape {
    Mask(Arc<Mask>),
    Blob(Arc<BlobData>),
}

impl Shape {
    fn mask(&self) -> &Mask {
        match self {
            Shape::Mask(m) => m,
            Shape::Blob(b) => &b.mask,
        }
    }
}

fn shape(x: &Dynamic, what: &str) -> Fallible<Shape> {
    if let Some(m) = x.clone().try_cast::<MaskVal>() {
        Ok(Shape::Mask(m.0))
    } else if let Some(b) = x.clone().try_cast::<Blob>() {
        Ok(Shape::Blob(b.0))
    } else {
        Err(runtime_error(format!(
            "{what} must be a mask or a blob, found {}",
            describe(x)
        )))
    }
}

fn blobs(x: &Dynamic, what: &str) -> Fallible<Vec<Blob>> {
    let Some(items) = x.clone().try_cast::<Array>() else {
        return Err(runtime_error(format!(
            "{what} must be an array of blobs (from components), found {}",
            describe(x)
        )));
    };
    items
        .into_iter()
        .enumerate()
        .map(|(i, item)| {
            item.clone().try_cast::<Blob>().ok_or_else(|| {
                runtime_error(format!(
                    "{what}[{i}] must be a blob, found {}",
                    describe(&item)
                ))
            })
        })
        .collect()
}

/// `[u, v]` as numbers.
fn pixel(x: &Dynamic, what: &str) -> Fallible<(f64, f64)> {
    let bad = || {
        runtime_error(format!(
            "{what} must be a pixel [u, v], found {}",
            describe(x)
        ))
    };
    let items = x.clone().try_cast::<Array>().ok_or_else(bad)?;
    if items.len() != 2 {
        return Err(bad());
    }
    Ok((
        finite(&items[0], &format!("{what}[0]"))?,
        finite(&items[1], &format!("{what}[1]"))?,
    ))
}

fn pixel_value((u, v): (f64, f64)) -> Dynamic {
    Dynamic::from_array(vec![Dynamic::from_float(u), Dynamic::from_float(v)])
}

fn ints<const N: usize>(values: [u32; N]) -> Dynamic {
    Dynamic::from_array(
        values
            .iter()
            .map(|&x| Dynamic::from_int(INT::from(x)))
            .collect(),
    )
}

/// The pixel `(u, v)` rounds to, which must be in the image.
fn image_pixel(frame: &ScriptFrame, u: &Dynamic, v: &Dynamic, what: &str) -> Fallible<(u32, u32)> {
    let (u, v) = (finite(u, what)?.round(), finite(v, what)?.round());
    if !frame.contains(u as i64, v as i64) {
        return Err(runtime_error(format!(
            "{what}: pixel ({u}, {v}) is outside the {}x{} image",
            frame.width, frame.height
        )));
    }
    Ok((u as u32, v as u32))
}

fn radius(x: &Dynamic, what: &str) -> Fallible<u32> {
    let r = number(x, what)?;
    if !(0.0..=MAX_RADIUS_PX as f64).contains(&r) || r.fract() != 0.0 {
        return Err(runtime_error(format!(
            "{what} must be a whole number of pixels in 0..={MAX_RADIUS_PX}, found {r}"
        )));
    }
    Ok(r as u32)
}

fn area_of(r: Roi) -> u64 {
    u64::from(r.width) * u64::from(r.height)
}

/// The smallest rectangle holding both.
fn union(a: Roi, b: Roi) -> Roi {
    if area_of(a) == 0 {
        return b;
    }
    if area_of(b) == 0 {
        return a;
    }
    let x0 = a.x.min(b.x);
    let y0 = a.y.min(b.y);
    let x1 = (a.x + a.width).max(b.x + b.width);
    let y1 = (a.y + a.height).max(b.y + b.height);
    Roi {
        x: x0,
        y: y0,
        width: x1 - x0,
        height: y1 - y0,
    }
}

/// Registers every operator, each closing over `ctx`.
pub(crate) fn register(engine: &mut rhai::Engine, ctx: &Arc<Context>) {
    engine.register_type_with_name::<MaskVal>("mask");
    engine.register_type_with_name::<Blob>("blob");
    for name in ["to_string", "to_debug"] {
        engine.register_fn(name, |m: &mut MaskVal| m.to_string());
        engine.register_fn(name, |b: &mut Blob| b.to_string());
    }
    engine.register_get("area", |b: &mut Blob| b.0.area as INT);
    engine.register_get("centroid", |b: &mut Blob| pixel_value(b.0.centroid));
    engine.register_get("bbox", |b: &mut Blob| ints(corners(b.0.bbox)));
    register_frame(engine, ctx);
    register_masks(engine, ctx);
    register_algebra(engine, ctx);
    register_blobs(engine, ctx);
    register_geometry(engine, ctx);
    register_pixels(engine);
}

fn register_frame(engine: &mut rhai::Engine, ctx: &Arc<Context>) {
    let c = Arc::clone(ctx);
    engine.register_fn("image_size", move || ints([c.frame.width, c.frame.height]));
    let c = Arc::clone(ctx);
    engine.register_fn("search_region", move || {
        ints(corners(c.frame.search_region))
    });
    let c = Arc::clone(ctx);
    engine.register_fn("objects", move || -> Array {
        c.frame
            .objects
            .iter()
            .map(|o| Dynamic::from(o.clone()))
            .collect()
    });
    let c = Arc::clone(ctx);
    engine.register_fn("instruction", move || c.frame.instruction.clone());
    let c = Arc::clone(ctx);
    engine.register_fn(
        "depth_at",
        move |u: Dynamic, v: Dynamic| -> Fallible<Dynamic> {
            let (u, v) = image_pixel(&c.frame, &u, &v, "depth_at(u, v)")?;
            Ok(c.frame
                .depth_at(u, v)
                .map_or(Dynamic::UNIT, Dynamic::from_float))
        },
    );
    let c = Arc::clone(ctx);
    engine.register_fn(
        "rgb_at",
        move |u: Dynamic, v: Dynamic| -> Fallible<Dynamic> {
            let (u, v) = image_pixel(&c.frame, &u, &v, "rgb_at(u, v)")?;
            Ok(ints(c.frame.rgb_at(u, v).map(u32::from)))
        },
    );
}

fn colour_words() -> String {
    let words: Vec<&str> = NAMED_COLOURS
        .iter()
        .flat_map(|(a, _)| a.iter().copied())
        .collect();
    words.join(", ")
}

fn hsv_range(h_lo: f64, h_hi: f64, s_min: f64, v_min: f64) -> Fallible<HsvRange> {
    let range = HsvRange::new((h_lo, h_hi), (s_min, 1.0), (v_min, 1.0));
    range
        .validate()
        .map_err(|e| runtime_error(format!("hsv_mask(h_lo, h_hi, s_min, v_min): {e}")))?;
    Ok(range)
}

fn register_masks(engine: &mut rhai::Engine, ctx: &Arc<Context>) {
    let c = Arc::clone(ctx);
    engine.register_fn("color_mask", move |name: &str| -> Fallible<MaskVal> {
        let range = color::colour_in_name(name).ok_or_else(|| {
            runtime_error(format!(
                "color_mask(\"{name}\"): no colour word in it (known: {}); for other colours use \
                 hsv_mask or rgb_distance_mask",
                colour_words()
            ))
        })?;
        let region = c.frame.search_region;
        c.budget.charge(area_of(region))?;
        Ok(MaskVal::new(color::mask(
            &c.frame.request(),
            &range.hsv,
            region,
        )))
    });
    let c = Arc::clone(ctx);
    engine.register_fn(
        "hsv_mask",
        move |h_lo: Dynamic, h_hi: Dynamic, s_min: Dynamic, v_min: Dynamic| -> Fallible<MaskVal> {
            let what = "hsv_mask(h_lo, h_hi, s_min, v_min)";
            let range = hsv_range(
                finite(&h_lo, what)?,
                finite(&h_hi, what)?,
                finite(&s_min, what)?,
                finite(&v_min, what)?,
            )?;
            let region = c.frame.search_region;
            c.budget.charge(area_of(region))?;
            Ok(MaskVal::new(color::mask(
                &c.frame.request(),
                &range,
                region,
            )))
        },
    );
    let c = Arc::clone(ctx);
    engine.register_fn(
        "rgb_distance_mask",
        move |r: Dynamic, g: Dynamic, b: Dynamic, tol: Dynamic| -> Fallible<MaskVal> {
            let what = "rgb_distance_mask(r, g, b, tol)";
            let target = [finite(&r, what)?, finite(&g, what)?, finite(&b, what)?];
            let tol = finite(&tol, what)?;
            if tol < 0.0 {
                return Err(runtime_error(format!(
                    "{what}: tol must be ≥ 0, found {tol}"
                )));
            }
            let region = c.frame.search_region;
            c.budget.charge(area_of(region))?;
            let tol2 = tol * tol;
            Ok(MaskVal::new(Mask::from_fn(region, |u, v| {
                let px = c.frame.rgb_at(u, v);
                let d2: f64 = (0..3).map(|i| (f64::from(px[i]) - target[i]).powi(2)).sum();
                d2 <= tol2
            })))
        },
    );
    let c = Arc::clone(ctx);
    engine.register_fn(
        "depth_mask",
        move |lo: Dynamic, hi: Dynamic| -> Fallible<MaskVal> {
            let what = "depth_mask(z_min, z_max)";
            let (lo, hi) = (finite(&lo, what)?, finite(&hi, what)?);
            let region = c.frame.search_region;
            c.budget.charge(area_of(region))?;
            Ok(MaskVal::new(Mask::from_fn(region, |u, v| {
                c.frame.depth_at(u, v).is_some_and(|z| z >= lo && z <= hi)
            })))
        },
    );
    let c = Arc::clone(ctx);
    engine.register_fn(
        "height_mask",
        move |lo: Dynamic, hi: Dynamic| -> Fallible<MaskVal> {
            let what = "height_mask(h_min, h_max)";
            let (lo, hi) = (finite(&lo, what)?, finite(&hi, what)?);
            let region = c.frame.search_region;
            c.budget.charge(area_of(region))?;
            Ok(MaskVal::new(Mask::from_fn(region, |u, v| {
                c.frame.point_at(u, v).is_some_and(|p| {
                    let h = c.frame.world_height(p);
                    h >= lo && h <= hi
                })
            })))
        },
    );
    let c = Arc::clone(ctx);
    engine.register_fn("top_face", move |m: Dynamic| -> Fallible<MaskVal> {
        top_face(&c, &m, DEFAULT_TOP_BAND_M)
    });
    let c = Arc::clone(ctx);
    engine.register_fn(
        "top_face",
        move |m: Dynamic, band: Dynamic| -> Fallible<MaskVal> {
            let band = finite(&band, "top_face(m, band_m)")?;
            if !(0.0..=0.5).contains(&band) {
                return Err(runtime_error(format!(
                    "top_face(m, band_m): band_m must be in 0..=0.5 metres, found {band}"
                )));
            }
            top_face(&c, &m, band)
        },
    );
    for (name, op) in [
        ("open_mask", Morph::Open),
        ("close_mask", Morph::Close),
        ("dilate_mask", Morph::Dilate),
        ("erode_mask", Morph::Erode),
    ] {
        let c = Arc::clone(ctx);
        engine.register_fn(name, move |m: Dynamic, r: Dynamic| -> Fallible<MaskVal> {
            let what = format!("{name}(m, r)");
            let m = shape(&m, &what)?;
            let r = radius(&r, &what)?;
            morph(&c, m.mask(), r, op).map(MaskVal::new)
        });
    }
    let c = Arc::clone(ctx);
    engine.register_fn("edges", move |m: Dynamic| -> Fallible<MaskVal> {
        let m = shape(&m, "edges(m)")?;
        let m = m.mask();
        c.budget.charge(area_of(m.region()))?;
        let inside = |u: Option<u32>, v: Option<u32>| match (u, v) {
            (Some(u), Some(v)) => m.contains(u, v),
            _ => false,
        };
        Ok(MaskVal::new(Mask::from_fn(m.region(), |u, v| {
            m.contains(u, v)
                && !(inside(u.checked_sub(1), Some(v))
                    && inside(u.checked_add(1), Some(v))
                    && inside(Some(u), v.checked_sub(1))
                    && inside(Some(u), v.checked_add(1)))
        })))
    });
}

fn top_face(c: &Context, m: &Dynamic, band: f64) -> Fallible<MaskVal> {
    let m = shape(m, "top_face(m)")?;
    let m = m.mask();
    c.budget.charge(area_of(m.region()))?;
    let mut seen: Vec<((u32, u32), f64)> = Vec::new();
    for (u, v) in m.pixels() {
        if let Some(p) = c.frame.point_at(u, v) {
            seen.push(((u, v), c.frame.world_height(p)));
        }
    }
    let mut heights: Vec<f64> = seen.iter().map(|(_, h)| *h).collect();
    let mut out = Mask::new(m.region());
    if let Some(top) = geometry::quantile(&mut heights, TOP_QUANTILE) {
        for ((u, v), h) in seen {
            if (h - top).abs() <= band {
                out.set(u, v, true);
            }
        }
    }
    Ok(MaskVal::new(out))
}

#[derive(Clone, Copy)]
enum Morph {
    Open,
    Close,
    Dilate,
    Erode,
}

fn morph(c: &Context, m: &Mask, r: u32, op: Morph) -> Fallible<Mask> {
    // Work over the region grown by the radius (within the image): a blob's mask covers only
    // its bounding box, whose border must count as outside the blob, not as an edge of the
    // world (erosion keeps pixels on the region's border, dilation cannot grow past it).
    let region = intersect(grow(m.region(), r + 1), c.frame.image());
    c.budget.charge(3 * area_of(region))?;
    let grown = Mask::from_fn(region, |u, v| m.contains(u, v));
    Ok(match op {
        Morph::Open => grown.open(r),
        Morph::Close => grown.dilate(r).erode(r),
        Morph::Dilate => grown.dilate(r),
        Morph::Erode => grown.erode(r),
    })
}

#[derive(Clone, Copy)]
enum Algebra {
    And,
    Or,
    Minus,
}

fn combine(c: &Context, a: &Mask, b: &Mask, op: Algebra) -> Fallible<MaskVal> {
    let region = match op {
        Algebra::And => intersect(a.region(), b.region()),
        Algebra::Or => union(a.region(), b.region()),
        Algebra::Minus => a.region(),
    };
    c.budget.charge(area_of(region))?;
    Ok(MaskVal::new(Mask::from_fn(region, |u, v| match op {
        Algebra::And => a.contains(u, v) && b.contains(u, v),
        Algebra::Or => a.contains(u, v) || b.contains(u, v),
        Algebra::Minus => a.contains(u, v) && !b.contains(u, v),
    })))
}

fn complement(c: &Context, m: &Mask) -> Fallible<MaskVal> {
    let region = c.frame.image();
    c.budget.charge(area_of(region))?;
    Ok(MaskVal::new(Mask::from_fn(region, |u, v| {
        !m.contains(u, v)
    })))
}

/// Registers `name(a, b)` for masks and blobs in every combination.
macro_rules! binary_shapes {
    ($engine:expr, $ctx:expr, $name:expr, $op:expr) => {{
        let (name, op): (&str, Algebra) = ($name, $op);
        let c = Arc::clone($ctx);
        $engine.register_fn(name, move |a: MaskVal, b: MaskVal| {
            combine(&c, &a.0, &b.0, op)
        });
        let c = Arc::clone($ctx);
        $engine.register_fn(name, move |a: MaskVal, b: Blob| {
            combine(&c, &a.0, &b.0.mask, op)
        });
        let c = Arc::clone($ctx);
        $engine.register_fn(name, move |a: Blob, b: MaskVal| {
            combine(&c, &a.0.mask, &b.0, op)
        });
        let c = Arc::clone($ctx);
        $engine.register_fn(name, move |a: Blob, b: Blob| {
            combine(&c, &a.0.mask, &b.0.mask, op)
        });
    }};
}

fn register_algebra(engine: &mut rhai::Engine, ctx: &Arc<Context>) {
    for (name, op) in [
        ("mask_and", Algebra::And),
        ("mask_or", Algebra::Or),
        ("mask_minus", Algebra::Minus),
    ] {
        let c = Arc::clone(ctx);
        engine.register_fn(name, move |a: Dynamic, b: Dynamic| -> Fallible<MaskVal> {
            let what = format!("{name}(a, b)");
            let (a, b) = (shape(&a, &what)?, shape(&b, &what)?);
            combine(&c, a.mask(), b.mask(), op)
        });
    }
    binary_shapes!(engine, ctx, "&", Algebra::And);
    binary_shapes!(engine, ctx, "|", Algebra::Or);
    binary_shapes!(engine, ctx, "-", Algebra::Minus);
    let c = Arc::clone(ctx);
    engine.register_fn("mask_not", move |m: Dynamic| -> Fallible<MaskVal> {
        let m = shape(&m, "mask_not(m)")?;
        complement(&c, m.mask())
    });
    let c = Arc::clone(ctx);
    engine.register_fn("!", move |m: MaskVal| complement(&c, &m.0));
    let c = Arc::clone(ctx);
    engine.register_fn("!", move |b: Blob| complement(&c, &b.0.mask));
}

fn components(c: &Context, m: &Dynamic, min_px: usize, what: &str) -> Fallible<Array> {
    let m = shape(m, what)?;
    let m = m.mask();
    c.budget.charge(2 * area_of(m.region()))?;
    let labeling = Labeling::of(m, Connectivity::Eight);
    let mut found: Vec<_> = labeling.at_least(min_px).collect();
    if found.len() > c.max_array_size {
        return Err(runtime_error(format!(
            "{what}: {} blobs, more than the array limit ({}); raise min_px or clean the mask \
             with open_mask first",
            found.len(),
            c.max_array_size
        )));
    }
    // Largest first; equal areas in label (row-major) order, so the order is deterministic.
    found.sort_by(|a, b| b.area.cmp(&a.area).then(a.label.cmp(&b.label)));
    let mut out = Array::with_capacity(found.len());
    for component in found {
        c.budget.charge(area_of(component.bbox))?;
        out.push(Dynamic::from(Blob(Arc::new(BlobData {
            mask: labeling.mask_of(component),
            area: component.area,
            centroid: component.centroid,
            bbox: component.bbox,
        }))));
    }
    Ok(out)
}

fn register_blobs(engine: &mut rhai::Engine, ctx: &Arc<Context>) {
    let c = Arc::clone(ctx);
    engine.register_fn("components", move |m: Dynamic| -> Fallible<Array> {
        components(&c, &m, DEFAULT_MIN_BLOB_PX, "components(m)")
    });
    let c = Arc::clone(ctx);
    engine.register_fn(
        "components",
        move |m: Dynamic, min_px: Dynamic| -> Fallible<Array> {
            let what = "components(m, min_px)";
            let n = number(&min_px, what)?;
            if !(n >= 1.0 && n.is_finite()) {
                return Err(runtime_error(format!(
                    "{what}: min_px must be ≥ 1, found {n}"
                )));
            }
            components(&c, &m, n as usize, what)
        },
    );
    engine.register_fn(
        "filter_area",
        |list: Dynamic, lo: Dynamic, hi: Dynamic| -> Fallible<Array> {
            let what = "filter_area(blobs, min_px, max_px)";
            let (lo, hi) = (number(&lo, what)?, number(&hi, what)?);
            Ok(blobs(&list, what)?
                .into_iter()
                .filter(|b| (lo..=hi).contains(&(b.0.area as f64)))
                .map(Dynamic::from)
                .collect())
        },
    );
    engine.register_fn("largest", |list: Dynamic| -> Fallible<Dynamic> {
        let list = blobs(&list, "largest(blobs)")?;
        // The first of equal areas (components are largest first already).
        let best = list.into_iter().fold(None::<Blob>, |best, b| match best {
            Some(x) if x.0.area >= b.0.area => Some(x),
            _ => Some(b),
        });
        Ok(best.map_or(Dynamic::UNIT, Dynamic::from))
    });
    engine.register_fn(
        "nearest",
        |list: Dynamic, p: Dynamic| -> Fallible<Dynamic> {
            let what = "nearest(blobs, [u, v])";
            let (u, v) = pixel(&p, what)?;
            let list = blobs(&list, what)?;
            let d2 = |b: &Blob| (b.0.centroid.0 - u).powi(2) + (b.0.centroid.1 - v).powi(2);
            let best = list.into_iter().fold(None::<Blob>, |best, b| match best {
                Some(x) if d2(&x) <= d2(&b) => Some(x),
                _ => Some(b),
            });
            Ok(best.map_or(Dynamic::UNIT, Dynamic::from))
        },
    );
}

/// The set pixels of a non-empty mask, or an error naming `what`.
fn pixels_of(c: &Context, m: &Mask, what: &str) -> Fallible<Vec<(f64, f64)>> {
    c.budget.charge(area_of(m.region()))?;
    let pixels: Vec<(f64, f64)> = m
        .pixels()
        .map(|(u, v)| (f64::from(u), f64::from(v)))
        .collect();
    if pixels.is_empty() {
        return Err(runtime_error(format!(
            "{what}: the mask is empty (nothing of that colour or depth there?)"
        )));
    }
    Ok(pixels)
}

/// Mean, and the principal direction with its two variances (largest first).
fn pca(pixels: &[(f64, f64)]) -> ((f64, f64), (f64, f64), [f64; 2]) {
    let n = pixels.len() as f64;
    let mu = pixels
        .iter()
        .copied()
        .fold((0.0, 0.0), |(a, b), (u, v)| (a + u, b + v));
    let mu = (mu.0 / n, mu.1 / n);
    let (mut suu, mut suv, mut svv) = (0.0, 0.0, 0.0);
    for (u, v) in pixels {
        let (du, dv) = (u - mu.0, v - mu.1);
        suu += du * du;
        suv += du * dv;
        svv += dv * dv;
    }
    let (suu, suv, svv) = (suu / n, suv / n, svv / n);
    let mid = 0.5 * (suu + svv);
    let spread = (0.25 * (suu - svv).powi(2) + suv * suv).sqrt();
    let (l1, l2) = (mid + spread, (mid - spread).max(0.0));
    let dir = if suv.abs() > 1e-12 {
        (l1 - svv, suv)
    } else if suu >= svv {
        (1.0, 0.0)
    } else {
        (0.0, 1.0)
    };
    let norm = (dir.0 * dir.0 + dir.1 * dir.1).sqrt();
    (mu, (dir.0 / norm, dir.1 / norm), [l1, l2])
}

fn register_geometry(engine: &mut rhai::Engine, ctx: &Arc<Context>) {
    let c = Arc::clone(ctx);
    engine.register_fn("area", move |m: Dynamic| -> Fallible<INT> {
        match shape(&m, "area(m)")? {
            Shape::Blob(b) => Ok(b.area as INT),
            Shape::Mask(m) => {
                c.budget.charge(area_of(m.region()))?;
                Ok(m.count() as INT)
            }
        }
    });
    let c = Arc::clone(ctx);
    engine.register_fn("centroid", move |m: Dynamic| -> Fallible<Dynamic> {
        match shape(&m, "centroid(m)")? {
            Shape::Blob(b) => Ok(pixel_value(b.centroid)),
            Shape::Mask(m) => {
                let pixels = pixels_of(&c, &m, "centroid(m)")?;
                let n = pixels.len() as f64;
                let s = pixels
                    .iter()
                    .fold((0.0, 0.0), |(a, b), (u, v)| (a + u, b + v));
                Ok(pixel_value((s.0 / n, s.1 / n)))
            }
        }
    });
    let c = Arc::clone(ctx);
    engine.register_fn("bbox", move |m: Dynamic| -> Fallible<Dynamic> {
        let m = shape(&m, "bbox(m)")?;
        c.budget.charge(area_of(m.mask().region()))?;
        let b = m
            .mask()
            .bounding_box()
            .ok_or_else(|| runtime_error("bbox(m): the mask is empty"))?;
        Ok(ints(corners(b)))
    });
    let c = Arc::clone(ctx);
    engine.register_fn("principal_axis", move |m: Dynamic| -> Fallible<Dynamic> {
        let what = "principal_axis(m)";
        let m = shape(&m, what)?;
        let pixels = pixels_of(&c, m.mask(), what)?;
        let (mu, a, _) = pca(&pixels);
        let mut t: Vec<f64> = pixels
            .iter()
            .map(|(u, v)| (u - mu.0) * a.0 + (v - mu.1) * a.1)
            .collect();
        let lo = geometry::quantile(&mut t, 0.02).unwrap_or(0.0);
        let hi = geometry::quantile(&mut t, 0.98).unwrap_or(0.0);
        if hi - lo < 0.5 {
            return Err(runtime_error(format!(
                "{what}: the mask is too small to have an axis ({} px)",
                pixels.len()
            )));
        }
        // Deterministic sign: towards the right of the image, or down when near vertical.
        let sign = if a.0.abs() >= 0.1 {
            a.0.signum()
        } else {
            a.1.signum()
        };
        let (lo, hi) = if sign >= 0.0 { (lo, hi) } else { (hi, lo) };
        let at = |t: f64| (mu.0 + a.0 * t, mu.1 + a.1 * t);
        Ok(Dynamic::from_array(vec![
            pixel_value(at(lo)),
            pixel_value(at(hi)),
        ]))
    });
    let c = Arc::clone(ctx);
    engine.register_fn("elongation", move |m: Dynamic| -> Fallible<FLOAT> {
        let m = shape(&m, "elongation(m)")?;
        let pixels = pixels_of(&c, m.mask(), "elongation(m)")?;
        let (_, _, [l1, l2]) = pca(&pixels);
        Ok(if l1 > 0.0 {
            1.0 - (l2 / l1).sqrt()
        } else {
            0.0
        })
    });
    let c = Arc::clone(ctx);
    engine.register_fn(
        "extreme_point",
        move |m: Dynamic, side: &str| -> Fallible<Dynamic> {
            let what = "extreme_point(m, side)";
            let m = shape(&m, what)?;
            let m = m.mask();
            c.budget.charge(area_of(m.region()))?;
            let pixels: Vec<(u32, u32)> = m.pixels().collect();
            if pixels.is_empty() {
                return Err(runtime_error(format!("{what}: the mask is empty")));
            }
            // (the coordinate that is extreme, the one to take the middle of), and whether the
            // extreme is the smallest.
            type Key = fn(&(u32, u32)) -> (u32, u32);
            let (key, smallest): (Key, bool) = match side {
                "top" => (|&(u, v)| (v, u), true),
                "bottom" => (|&(u, v)| (v, u), false),
                "left" => (|&(u, v)| (u, v), true),
                "right" => (|&(u, v)| (u, v), false),
                other => {
                    return Err(runtime_error(format!(
                        "{what}: side must be \"top\", \"bottom\", \"left\" or \"right\", found \
                         \"{other}\""
                    )));
                }
            };
            let extreme = pixels.iter().map(|p| key(p).0);
            let target = if smallest {
                extreme.min()
            } else {
                extreme.max()
            }
            .unwrap_or(0);
            let mut along: Vec<u32> = pixels
                .iter()
                .map(key)
                .filter(|(e, _)| *e == target)
                .map(|(_, o)| o)
                .collect();
            along.sort_unstable();
            let middle = f64::from(along[along.len() / 2]);
            let point = if matches!(side, "top" | "bottom") {
                (middle, f64::from(target))
            } else {
                (f64::from(target), middle)
            };
            Ok(pixel_value(point))
        },
    );
}

fn register_pixels(engine: &mut rhai::Engine) {
    engine.register_fn("midpoint", |p: Dynamic, q: Dynamic| -> Fallible<Dynamic> {
        let what = "midpoint(p, q)";
        let (p, q) = (pixel(&p, what)?, pixel(&q, what)?);
        Ok(pixel_value((0.5 * (p.0 + q.0), 0.5 * (p.1 + q.1))))
    });
    engine.register_fn(
        "lerp",
        |p: Dynamic, q: Dynamic, t: Dynamic| -> Fallible<Dynamic> {
            let what = "lerp(p, q, t)";
            let (p, q, t) = (pixel(&p, what)?, pixel(&q, what)?, finite(&t, what)?);
            Ok(pixel_value((p.0 + (q.0 - p.0) * t, p.1 + (q.1 - p.1) * t)))
        },
    );
    engine.register_fn("distance_px", |p: Dynamic, q: Dynamic| -> Fallible<FLOAT> {
        let what = "distance_px(p, q)";
        let (p, q) = (pixel(&p, what)?, pixel(&q, what)?);
        Ok(((p.0 - q.0).powi(2) + (p.1 - q.1).powi(2)).sqrt())
    });
}
