//! Binding the UR closed form ([`crate::ur`]) to a chain read from a URDF: the constant base
//! and tool transforms between the two are measured from the chain, then verified. It sits
//! apart from `model` and `ur` because it needs both, while `model` only stores the result.

use std::f64::consts::PI;

use nalgebra::Translation3;

use crate::error::RobotError;
use crate::model::{JointKind, Robot};
use crate::ur::{UrClosedForm, UrParams, dh_fk, pose_error};
use trex_geometry::{SeededRng, XorShift64};

impl Robot {
    /// Enables the UR closed form for this chain. The chain must have six revolute joints and
    /// match the DH model `params` up to constant base and tool transforms, which are measured
    /// from the URDF (joint 1's frame at q = 0 sits d1 above DH frame 0) and then verified at
    /// random joint vectors to 1e-9.
    pub fn with_ur_closed_form(mut self, params: UrParams) -> Result<Robot, RobotError> {
        if self.dof() != 6 || (0..6).any(|i| self.joint_kind(i) != JointKind::Revolute) {
            return Err(RobotError::ClosedForm {
                problem: format!(
                    "needs 6 revolute joints, the chain `{}` → `{}` has {} moving joints",
                    self.base_link(),
                    self.tip_link(),
                    self.dof()
                ),
            });
        }
        let base = self.joints[0].origin * Translation3::new(0.0, 0.0, -params.d1);
        let zero = [0.0; 6];
        let tool = (base * dh_fk(&params, &zero)).inverse() * self.fk(&zero);
        let mut rng = XorShift64::new(0x0DE5);
        for _ in 0..32 {
            let q: [f64; 6] = std::array::from_fn(|_| rng.uniform(-PI, PI));
            let (dp, dr) = pose_error(&self.fk(&q), &(base * dh_fk(&params, &q) * tool));
            if dp > 1e-9 || dr > 1e-9 {
                return Err(RobotError::ClosedForm {
                    problem: format!(
                        "the URDF chain does not match the DH parameters {params:?}: at q = {q:?} \
                         they differ by {dp:.3e} m, {dr:.3e} rad"
                    ),
                });
            }
        }
        self.closed_form = Some(UrClosedForm { params, base, tool });
        Ok(self)
    }

    /// The same robot with the closed form switched off: [`Robot::ik`] then goes numerical.
    pub fn without_closed_form(mut self) -> Robot {
        self.closed_form = None;
        self
    }

    /// Whether [`Robot::ik`] uses the closed form instead of the numerical solver.
    pub fn has_closed_form(&self) -> bool {
        self.closed_form.is_some()
    }
}
