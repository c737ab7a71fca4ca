//! The registration table: every operator's script name, how its errors name the call, and
//! the Rust function it runs. Argument conversion ([`Arg`]), the result's conversion
//! ([`IntoScript`]) and turning an [`OpError`] into a script error happen here, once, in
//! the adapters; the pixel-work budget reaches the operators through the [`Context`] they
//! are given, and each charges it before the work it measures.

use super::args::{Arg, IntoScript, MinPx, Number, Radius, TopBand};
use super::{Context, OpError, OpResult, Shape};
use super::{DEFAULT_MIN_BLOB_PX, DEFAULT_TOP_BAND_M};
use super::{algebra, blobs, frame, geometry, masks, morphology, pixel};
use crate::values::{Blob, MaskVal, corners};
use algebra::Algebra;
use morphology::Morph;
use rhai::{Dynamic, EvalAltResult, INT, Position};
use std::sync::Arc;

/// Registers the script types and every operator, each holding `ctx`.
pub(crate) fn register(engine: &mut rhai::Engine, ctx: &Arc<Context>) {
    register_types(engine);
    let mut t = Table { engine, ctx };

    // The image.
    t.op0("image_size", |c| Ok(frame::image_size(c)));
    t.op0("search_region", |c| Ok(frame::search_region(c)));
    t.op0("objects", |c| Ok(frame::objects(c)));
    t.op0("instruction", |c| Ok(frame::instruction(c)));
    t.op2("depth_at", "depth_at(u, v)", frame::depth_at);
    t.op2("rgb_at", "rgb_at(u, v)", frame::rgb_at);

    // Image masks.
    t.op1("color_mask", "color_mask(word)", |c, word: String| {
        masks::color_mask(c, &word)
    });
    t.op4(
        "hsv_mask",
        "hsv_mask(h_lo, h_hi, s_min, v_min)",
        masks::hsv_mask,
    );
    t.op4(
        "rgb_distance_mask",
        "rgb_distance_mask(r, g, b, tol)",
        masks::rgb_distance_mask,
    );
    t.op2("depth_mask", "depth_mask(z_min, z_max)", masks::depth_mask);
    t.op2(
        "height_mask",
        "height_mask(h_min, h_max)",
        masks::height_mask,
    );
    t.op1("top_face", "top_face(m)", |c, m: Shape| {
        masks::top_face(c, m.mask(), DEFAULT_TOP_BAND_M)
    });
    // Its mask argument is named as in the one-argument form; the band names the call.
    t.op2("top_face", "top_face(m)", |c, m: Shape, band: TopBand| {
        masks::top_face(c, m.mask(), band.0)
    });

    // Morphology.
    for (name, what, op) in [
        ("open_mask", "open_mask(m, r)", Morph::Open),
        ("close_mask", "close_mask(m, r)", Morph::Close),
        ("dilate_mask", "dilate_mask(m, r)", Morph::Dilate),
        ("erode_mask", "erode_mask(m, r)", Morph::Erode),
    ] {
        t.op2(name, what, move |c, m: Shape, r: Radius| {
            morphology::morph(c, m.mask(), r.0, op)
        });
    }
    t.op1("edges", "edges(m)", |c, m: Shape| {
        morphology::edges(c, m.mask())
    });

    // Mask algebra: named functions take anything and say what is wrong; the operators take
    // masks and blobs only (anything else is no overload of `&`).
    for (name, what, symbol, op) in [
        ("mask_and", "mask_and(a, b)", "&", Algebra::And),
        ("mask_or", "mask_or(a, b)", "|", Algebra::Or),
        ("mask_minus", "mask_minus(a, b)", "-", Algebra::Minus),
    ] {
        t.op2(name, what, move |c, a: Shape, b: Shape| {
            algebra::combine(c, a.mask(), b.mask(), op)
        });
        t.shape_operator::<MaskVal, MaskVal>(symbol, op);
        t.shape_operator::<MaskVal, Blob>(symbol, op);
        t.shape_operator::<Blob, MaskVal>(symbol, op);
        t.shape_operator::<Blob, Blob>(symbol, op);
    }
    t.op1("mask_not", "mask_not(m)", |c, m: Shape| {
        algebra::complement(c, m.mask())
    });
    t.op1("!", "!m", |c, m: MaskVal| algebra::complement(c, &m.0));
    t.op1("!", "!m", |c, b: Blob| algebra::complement(c, &b.0.mask));

    // Blobs.
    t.op1("components", "components(m)", |c, m: Shape| {
        blobs::components(c, m.mask(), DEFAULT_MIN_BLOB_PX, "components(m)")
    });
    t.op2(
        "components",
        "components(m, min_px)",
        |c, m: Shape, min_px: MinPx| {
            blobs::components(c, m.mask(), min_px.0, "components(m, min_px)")
        },
    );
    t.op3(
        "filter_area",
        "filter_area(blobs, min_px, max_px)",
        |_, list, lo: Number, hi: Number| Ok(blobs::filter_area(list, lo.0, hi.0)),
    );
    t.op1("largest", "largest(blobs)", |_, list| {
        Ok(blobs::largest(list))
    });
    t.op2("nearest", "nearest(blobs, [u, v])", |_, list, p| {
        Ok(blobs::nearest(list, p))
    });

    // Geometry.
    t.op1("area", "area(m)", |c, m: Shape| geometry::area(c, &m));
    t.op1("centroid", "centroid(m)", |c, m: Shape| {
        geometry::centroid(c, &m)
    });
    t.op1("bbox", "bbox(m)", |c, m: Shape| geometry::bbox(c, m.mask()));
    t.op1("principal_axis", "principal_axis(m)", |c, m: Shape| {
        geometry::principal_axis(c, m.mask())
    });
    t.op1("elongation", "elongation(m)", |c, m: Shape| {
        geometry::elongation(c, m.mask())
    });
    t.op2(
        "extreme_point",
        "extreme_point(m, side)",
        |c, m: Shape, side: String| geometry::extreme_point(c, m.mask(), &side),
    );

    // Pixels.
    t.op2("midpoint", "midpoint(p, q)", |_, p, q| {
        Ok(pixel::midpoint(p, q))
    });
    t.op3("lerp", "lerp(p, q, t)", |_, p, q, k| {
        Ok(pixel::lerp(p, q, k))
    });
    t.op2("distance_px", "distance_px(p, q)", |_, p, q| {
        Ok(pixel::distance_px(p, q))
    });
}

/// The script types, how they print, and a blob's fields.
fn register_types(engine: &mut rhai::Engine) {
    engine.register_type_with_name::<MaskVal>("mask");
    engine.register_type_with_name::<Blob>("blob");
    for name in ["to_string", "to_debug"] {
        engine.register_fn(name, |m: &mut MaskVal| m.to_string());
        engine.register_fn(name, |b: &mut Blob| b.to_string());
    }
    engine.register_get("area", |b: &mut Blob| b.0.area as INT);
    engine.register_get("centroid", |b: &mut Blob| b.0.centroid.into_script());
    engine.register_get("bbox", |b: &mut Blob| corners(b.0.bbox).into_script());
}

/// Registers operators into `engine`, each with its own handle on the run's context.
struct Table<'a> {
    engine: &'a mut rhai::Engine,
    ctx: &'a Arc<Context>,
}

fn script_error(e: OpError) -> Box<EvalAltResult> {
    EvalAltResult::ErrorRuntime(Dynamic::from(e.0), Position::NONE).into()
}

/// `opN(name, what, op)`: registers `name` with N arguments, each converted by its [`Arg`]
/// (errors naming the call as `what`), in order; then `op` runs on the context and the
/// converted arguments, and its result becomes a script value.
macro_rules! adapters {
    ($($method:ident($($arg:ident: $ty:ident),+);)+) => {$(
        fn $method<$($ty: Arg,)+ R: IntoScript>(
            &mut self,
            name: &'static str,
            what: &'static str,
            op: impl Fn(&Context, $($ty),+) -> OpResult<R> + Send + Sync + 'static,
        ) {
            let ctx = Arc::clone(self.ctx);
            self.engine.register_fn(
                name,
                move |$($arg: $ty::Raw),+| -> Result<Dynamic, Box<EvalAltResult>> {
                    let call = || {
                        $(let $arg = $ty::from_raw($arg, what)?;)+
                        op(&ctx, $($arg),+).map(IntoScript::into_script)
                    };
                    call().map_err(script_error)
                },
            );
        }
    )+};
}

impl Table<'_> {
    /// Registers `name()`.
    fn op0<R: IntoScript>(
        &mut self,
        name: &'static str,
        op: impl Fn(&Context) -> OpResult<R> + Send + Sync + 'static,
    ) {
        let ctx = Arc::clone(self.ctx);
        self.engine
            .register_fn(name, move || -> Result<Dynamic, Box<EvalAltResult>> {
                op(&ctx).map(IntoScript::into_script).map_err(script_error)
            });
    }

    adapters! {
        op1(a: A);
        op2(a: A, b: B);
        op3(a: A, b: B, c: C);
        op4(a: A, b: B, c: C, d: D);
    }

    /// Registers the operator `symbol` for a `A`, `B` pair of masks and blobs.
    fn shape_operator<A, B>(&mut self, symbol: &'static str, op: Algebra)
    where
        A: Arg + Into<Shape>,
        B: Arg + Into<Shape>,
    {
        self.op2(symbol, symbol, move |c, a: A, b: B| {
            let (a, b): (Shape, Shape) = (a.into(), b.into());
            algebra::combine(c, a.mask(), b.mask(), op)
        });
    }
}
