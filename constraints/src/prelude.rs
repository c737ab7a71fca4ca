//! The prelude: the functions and types a constraint script sees, registered into a raw Rhai
//! engine. `prelude.md` documents every one of them for the VLM; keep the two in step (the
//! tests call each documented function).

use rhai::{Array, Dynamic, EvalAltResult, FLOAT, INT, ImmutableString};

use crate::values::{NamedPointsVal, ObjectVal, PoseVal, RepsVal, Vec3, VectorVal, runtime_error};

type Fallible<T> = Result<T, Box<EvalAltResult>>;

/// Below this length a vector has no direction: normalising it would only amplify noise.
const TINY: f64 = 1e-12;

pub(crate) const DOC: &str = include_str!("prelude.md");

pub(crate) fn register(engine: &mut rhai::Engine) {
    register_numbers(engine);
    register_vec3(engine);
    register_geometry(engine);
    register_arrays(engine);
    register_poses(engine);
    register_reps(engine);
}

/// A script number (int or float) as f64; `what` names the function and argument for errors.
fn number(value: &Dynamic, what: &str) -> Fallible<f64> {
    if let Ok(x) = value.as_float() {
        Ok(x)
    } else if let Ok(n) = value.as_int() {
        Ok(n as f64)
    } else {
        Err(runtime_error(format!(
            "{what} must be a number, found {}",
            value.type_name()
        )))
    }
}

/// Registers `name(x)` for ints and floats alike, both giving a float.
macro_rules! unary {
    ($engine:expr, $name:literal, $f:expr) => {{
        let f: fn(f64) -> f64 = $f;
        $engine.register_fn($name, move |x: FLOAT| f(x));
        $engine.register_fn($name, move |x: INT| f(x as FLOAT));
    }};
}

/// Registers `name(a, b)` for every mix of ints and floats, giving a float.
macro_rules! binary {
    ($engine:expr, $name:literal, $f:expr) => {{
        let f: fn(f64, f64) -> f64 = $f;
        $engine.register_fn($name, move |a: FLOAT, b: FLOAT| f(a, b));
        $engine.register_fn($name, move |a: INT, b: FLOAT| f(a as FLOAT, b));
        $engine.register_fn($name, move |a: FLOAT, b: INT| f(a, b as FLOAT));
        $engine.register_fn($name, move |a: INT, b: INT| f(a as FLOAT, b as FLOAT));
    }};
}

fn register_numbers(engine: &mut rhai::Engine) {
    // `/` on two ints is float division: a VLM writes `1/2` and means 0.5. This only takes
    // effect because the engine runs with fast operators off (see engine.rs).
    engine.register_fn("/", |a: INT, b: INT| -> Fallible<FLOAT> {
        if b == 0 {
            return Err(runtime_error("division by zero"));
        }
        Ok(a as FLOAT / b as FLOAT)
    });

    // `x /= n` on an int x would otherwise stay integer division (Rhai's built-in op-assign).
    // Registered for any left-hand side, so it must also serve floats and vec3.
    engine.register_fn("/=", |x: &mut Dynamic, n: INT| -> Fallible<()> {
        if n == 0 {
            return Err(runtime_error("division by zero"));
        }
        let divided = if let Ok(a) = x.as_int() {
            Dynamic::from_float(a as FLOAT / n as FLOAT)
        } else if let Ok(a) = x.as_float() {
            Dynamic::from_float(a / n as FLOAT)
        } else if let Some(v) = x.clone().try_cast::<Vec3>() {
            Dynamic::from(divide(v, n as FLOAT)?)
        } else {
            return Err(runtime_error(format!(
                "cannot divide a {} by a number",
                x.type_name()
            )));
        };
        *x = divided;
        Ok(())
    });

    unary!(engine, "sqrt", f64::sqrt);
    unary!(engine, "sq", |x| x * x);
    unary!(engine, "relu", |x| x.max(0.0));
    unary!(engine, "deg", f64::to_degrees);
    unary!(engine, "rad", f64::to_radians);
    unary!(engine, "sin", f64::sin);
    unary!(engine, "cos", f64::cos);
    unary!(engine, "tan", f64::tan);
    unary!(engine, "asin", f64::asin);
    unary!(engine, "acos", f64::acos);
    unary!(engine, "atan", f64::atan);
    unary!(engine, "floor", f64::floor);
    unary!(engine, "ceiling", f64::ceil);
    unary!(engine, "round", f64::round);
    unary!(engine, "sign", |x| if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        0.0
    });
    unary!(engine, "exp", f64::exp);
    unary!(engine, "ln", f64::ln);
    unary!(engine, "log10", f64::log10);
    engine.register_fn("abs", |x: FLOAT| x.abs());
    engine.register_fn("abs", |x: INT| -> Fallible<INT> {
        x.checked_abs()
            .ok_or_else(|| runtime_error("abs: integer overflow"))
    });
    binary!(engine, "pow", f64::powf);
    binary!(engine, "atan2", f64::atan2);
    // max/min keep two ints an int; any float makes the result a float.
    binary!(engine, "max", f64::max);
    binary!(engine, "min", f64::min);
    engine.register_fn("max", |a: INT, b: INT| a.max(b));
    engine.register_fn("min", |a: INT, b: INT| a.min(b));
    engine.register_fn("pi", || std::f64::consts::PI);
    engine.register_fn(
        "clamp",
        |x: Dynamic, lo: Dynamic, hi: Dynamic| -> Fallible<FLOAT> {
            let x = number(&x, "clamp: x")?;
            let lo = number(&lo, "clamp: lo")?;
            let hi = number(&hi, "clamp: hi")?;
            if lo > hi {
                return Err(runtime_error(format!(
                    "clamp: lo ({lo}) is above hi ({hi})"
                )));
            }
            Ok(x.clamp(lo, hi))
        },
    );
    engine.register_fn(
        "lerp",
        |a: Dynamic, b: Dynamic, t: Dynamic| -> Fallible<Dynamic> {
            let t = number(&t, "lerp: t")?;
            if let (Some(a), Some(b)) = (a.clone().try_cast::<Vec3>(), b.clone().try_cast::<Vec3>())
            {
                return Ok(Dynamic::from(Vec3(a.0 + (b.0 - a.0) * t)));
            }
            let a = number(&a, "lerp: a (a number or two vec3)")?;
            let b = number(&b, "lerp: b (a number or two vec3)")?;
            Ok(Dynamic::from_float(a + (b - a) * t))
        },
    );
}

fn register_vec3(engine: &mut rhai::Engine) {
    engine.register_type_with_name::<Vec3>("vec3");
    // One overload per mix of int and float arguments: resolving typed overloads is several
    // times faster than Rhai's fallback search over Dynamic parameters, and vec3 is hot.
    macro_rules! vec3_overloads {
        ($($x:ty, $y:ty, $z:ty);*) => {$(
            engine.register_fn("vec3", |x: $x, y: $y, z: $z| {
                Vec3(nalgebra::Vector3::new(x as FLOAT, y as FLOAT, z as FLOAT))
            });
        )*};
    }
    vec3_overloads!(FLOAT, FLOAT, FLOAT; FLOAT, FLOAT, INT; FLOAT, INT, FLOAT; FLOAT, INT, INT;
                    INT, FLOAT, FLOAT; INT, FLOAT, INT; INT, INT, FLOAT; INT, INT, INT);
    engine.register_fn("up", || Vec3(nalgebra::Vector3::z()));
    engine
        .register_get("x", |v: &mut Vec3| v.0.x)
        .register_get("y", |v: &mut Vec3| v.0.y)
        .register_get("z", |v: &mut Vec3| v.0.z)
        .register_set("x", |v: &mut Vec3, x: FLOAT| v.0.x = x)
        .register_set("y", |v: &mut Vec3, y: FLOAT| v.0.y = y)
        .register_set("z", |v: &mut Vec3, z: FLOAT| v.0.z = z)
        .register_set("x", |v: &mut Vec3, x: INT| v.0.x = x as FLOAT)
        .register_set("y", |v: &mut Vec3, y: INT| v.0.y = y as FLOAT)
        .register_set("z", |v: &mut Vec3, z: INT| v.0.z = z as FLOAT);

    engine.register_fn("+", |a: Vec3, b: Vec3| Vec3(a.0 + b.0));
    engine.register_fn("-", |a: Vec3, b: Vec3| Vec3(a.0 - b.0));
    engine.register_fn("-", |a: Vec3| Vec3(-a.0));
    engine.register_fn("+", |a: Vec3| a);
    engine.register_fn("*", |a: Vec3, s: FLOAT| Vec3(a.0 * s));
    engine.register_fn("*", |a: Vec3, s: INT| Vec3(a.0 * s as FLOAT));
    engine.register_fn("*", |s: FLOAT, a: Vec3| Vec3(a.0 * s));
    engine.register_fn("*", |s: INT, a: Vec3| Vec3(a.0 * s as FLOAT));
    engine.register_fn("/", |a: Vec3, s: FLOAT| divide(a, s));
    engine.register_fn("/", |a: Vec3, s: INT| divide(a, s as FLOAT));
    engine.register_fn("==", |a: Vec3, b: Vec3| a == b);
    engine.register_fn("!=", |a: Vec3, b: Vec3| a != b);
    engine.register_fn("to_string", |v: &mut Vec3| v.to_string());
    engine.register_fn("to_debug", |v: &mut Vec3| v.to_string());

    engine.register_fn("norm", |v: Vec3| v.0.norm());
    engine.register_fn("length", |v: Vec3| v.0.norm());
    engine.register_fn("dot", |a: Vec3, b: Vec3| a.0.dot(&b.0));
    engine.register_fn("cross", |a: Vec3, b: Vec3| Vec3(a.0.cross(&b.0)));
    engine.register_fn("normalize", |v: Vec3| unit(v, "normalize"));
    engine.register_fn("distance", |a: Vec3, b: Vec3| (a.0 - b.0).norm());
    engine.register_fn("angle", |a: Vec3, b: Vec3| -> Fallible<FLOAT> {
        let (a, b) = (unit(a, "angle")?, unit(b, "angle")?);
        // atan2 of |a×b| and a·b stays accurate near 0 and π, where acos(a·b) loses digits.
        Ok(a.0.cross(&b.0).norm().atan2(a.0.dot(&b.0)))
    });
}

fn divide(a: Vec3, s: f64) -> Fallible<Vec3> {
    if s == 0.0 {
        return Err(runtime_error("division of a vec3 by zero"));
    }
    Ok(Vec3(a.0 / s))
}

/// The unit vector along `v`, or an error naming `what` if `v` has no direction.
fn unit(v: Vec3, what: &str) -> Fallible<Vec3> {
    let n = v.0.norm();
    if n < TINY || !n.is_finite() {
        return Err(runtime_error(format!(
            "{what}: {v} has no direction (zero length)"
        )));
    }
    Ok(Vec3(v.0 / n))
}

fn register_geometry(engine: &mut rhai::Engine) {
    engine.register_fn("project", |v: Vec3, onto: Vec3| -> Fallible<Vec3> {
        let d = unit(onto, "project")?;
        Ok(Vec3(d.0 * v.0.dot(&d.0)))
    });
    engine.register_fn(
        "project_on_plane",
        |v: Vec3, normal: Vec3| -> Fallible<Vec3> {
            let n = unit(normal, "project_on_plane")?;
            Ok(Vec3(v.0 - n.0 * v.0.dot(&n.0)))
        },
    );
    engine.register_fn(
        "distance_to_plane",
        |p: Vec3, on_plane: Vec3, normal: Vec3| -> Fallible<FLOAT> {
            let n = unit(normal, "distance_to_plane")?;
            Ok((p.0 - on_plane.0).dot(&n.0))
        },
    );
    engine.register_fn(
        "distance_to_line",
        |p: Vec3, a: Vec3, b: Vec3| -> Fallible<FLOAT> {
            let d = unit(Vec3(b.0 - a.0), "distance_to_line (a and b coincide)")?;
            let ap = p.0 - a.0;
            Ok((ap - d.0 * ap.dot(&d.0)).norm())
        },
    );
    engine.register_fn("distance_to_segment", |p: Vec3, a: Vec3, b: Vec3| {
        let ab = b.0 - a.0;
        let length_sq = ab.norm_squared();
        // A degenerate segment is its one point.
        let t = if length_sq < TINY * TINY {
            0.0
        } else {
            ((p.0 - a.0).dot(&ab) / length_sq).clamp(0.0, 1.0)
        };
        (p.0 - (a.0 + ab * t)).norm()
    });
}

fn register_arrays(engine: &mut rhai::Engine) {
    engine.register_fn("mean", |items: Array| -> Fallible<Dynamic> {
        if items.is_empty() {
            return Err(runtime_error("mean: the array is empty"));
        }
        let n = items.len() as f64;
        match sum(&items, "mean")? {
            Sum::Vec3(v) => Ok(Dynamic::from(Vec3(v / n))),
            Sum::Number(x) => Ok(Dynamic::from_float(x / n)),
        }
    });
    engine.register_fn("sum", |items: Array| -> Fallible<Dynamic> {
        Ok(match sum(&items, "sum")? {
            Sum::Vec3(v) => Dynamic::from(Vec3(v)),
            Sum::Number(x) => Dynamic::from_float(x),
        })
    });
    engine.register_fn("max_of", |items: Array| fold(&items, "max_of", f64::max));
    engine.register_fn("min_of", |items: Array| fold(&items, "min_of", f64::min));
}

enum Sum {
    Vec3(nalgebra::Vector3<f64>),
    Number(f64),
}

/// Sum of an array that is all vec3 or all numbers (an empty one sums to 0.0).
fn sum(items: &Array, what: &str) -> Fallible<Sum> {
    if items.first().is_some_and(|first| first.is::<Vec3>()) {
        let mut total = nalgebra::Vector3::zeros();
        for (i, item) in items.iter().enumerate() {
            let v = item.clone().try_cast::<Vec3>().ok_or_else(|| {
                runtime_error(format!(
                    "{what}: element {i} is {}, not vec3 like element 0",
                    item.type_name()
                ))
            })?;
            total += v.0;
        }
        return Ok(Sum::Vec3(total));
    }
    let mut total = 0.0;
    for (i, item) in items.iter().enumerate() {
        total += number(item, &format!("{what}: element {i}"))?;
    }
    Ok(Sum::Number(total))
}

fn fold(items: &Array, what: &str, f: fn(f64, f64) -> f64) -> Fallible<FLOAT> {
    let mut values = items
        .iter()
        .enumerate()
        .map(|(i, item)| number(item, &format!("{what}: element {i}")));
    let first = values
        .next()
        .ok_or_else(|| runtime_error(format!("{what}: the array is empty")))??;
    values.try_fold(first, |acc, x| Ok(f(acc, x?)))
}

fn register_poses(engine: &mut rhai::Engine) {
    engine.register_type_with_name::<PoseVal>("pose");
    engine
        .register_get("pos", |p: &mut PoseVal| Vec3(p.pos))
        .register_get("x", |p: &mut PoseVal| p.axis(0))
        .register_get("y", |p: &mut PoseVal| p.axis(1))
        .register_get("z", |p: &mut PoseVal| p.axis(2));
    engine.register_fn("to_world", |p: PoseVal, local: Vec3| {
        Vec3(p.pos + p.rot * local.0)
    });
    engine.register_fn("to_local", |p: PoseVal, world: Vec3| {
        Vec3(p.rot.transpose() * (world.0 - p.pos))
    });
    engine.register_fn("rot_angle", |a: PoseVal, b: PoseVal| {
        // The angle θ of the relative rotation R = Raᵀ·Rb: trace(R) − 1 = 2 cos θ and the
        // skew part of R has norm 2 sin θ. atan2 of the two stays exact near θ = 0, where
        // acos of the trace alone loses half the digits (1e-8 rad for equal orientations).
        let r = a.rot.transpose() * b.rot;
        let skew = nalgebra::Vector3::new(
            r[(2, 1)] - r[(1, 2)],
            r[(0, 2)] - r[(2, 0)],
            r[(1, 0)] - r[(0, 1)],
        );
        skew.norm().atan2(r.trace() - 1.0)
    });
    engine.register_fn("to_string", |p: &mut PoseVal| p.to_string());
    engine.register_fn("to_debug", |p: &mut PoseVal| p.to_string());

    engine.register_type_with_name::<VectorVal>("vector");
    engine
        .register_get("start", |v: &mut VectorVal| Vec3(v.start))
        .register_get("end", |v: &mut VectorVal| Vec3(v.end))
        .register_get("length", |v: &mut VectorVal| (v.end - v.start).norm())
        .register_get("dir", |v: &mut VectorVal| {
            unit(
                Vec3(v.end - v.start),
                "vector .dir (start and end coincide)",
            )
        });
    engine.register_fn("to_string", |v: &mut VectorVal| v.to_string());
    engine.register_fn("to_debug", |v: &mut VectorVal| v.to_string());
}

fn register_reps(engine: &mut rhai::Engine) {
    engine.register_type_with_name::<RepsVal>("reps");
    engine.register_indexer_get(|reps: &mut RepsVal, name: ImmutableString| reps.object(&name));
    // `"name" in reps` calls contains(reps, "name").
    engine.register_fn("contains", |reps: &mut RepsVal, name: ImmutableString| {
        reps.contains(&name)
    });
    engine.register_fn("names", |reps: &mut RepsVal| reps.names());
    engine.register_get("item", |reps: &mut RepsVal| reps.item());
    engine.register_fn("to_string", |r: &mut RepsVal| r.to_string());
    engine.register_fn("to_debug", |r: &mut RepsVal| r.to_string());

    engine.register_type_with_name::<ObjectVal>("object");
    engine
        .register_get("name", |o: &mut ObjectVal| o.name())
        .register_get("kind", |o: &mut ObjectVal| o.kind().to_owned());
    for field in [
        "point",
        "points",
        "named",
        "vector",
        "vectors",
        "pose",
        "state",
        "states",
        "transitions",
        "order",
    ] {
        engine.register_get(field, move |o: &mut ObjectVal| o.field(field));
    }
    engine.register_fn("to_string", |o: &mut ObjectVal| o.to_string());
    engine.register_fn("to_debug", |o: &mut ObjectVal| o.to_string());

    // Rhai falls back to this string indexer for `named.front_left` too.
    engine.register_type_with_name::<NamedPointsVal>("named points");
    engine
        .register_indexer_get(|named: &mut NamedPointsVal, name: ImmutableString| named.get(&name));
    engine.register_fn("names", |named: &mut NamedPointsVal| named.names());
    engine.register_fn("to_string", |n: &mut NamedPointsVal| n.to_string());
    engine.register_fn("to_debug", |n: &mut NamedPointsVal| n.to_string());
}
