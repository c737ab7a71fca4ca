//! `trajectory.json` byte for byte: the field names, their order, the enums' spellings, how
//! numbers and an absent `reason` are written. Other tools read these files, so any change
//! here is a format change, never a refactoring detail.

use std::f64::consts::FRAC_PI_2;
use trex_trajectory::{
    ConstraintCost, ConstraintRole, GripperCommand, IkStatus, PlanTrajectory, StageReport,
    StageStatus, StageTrajectory, Waypoint,
};

const IDENTITY: [[f64; 4]; 4] = [
    [1.0, 0.0, 0.0, 0.0],
    [0.0, 1.0, 0.0, 0.0],
    [0.0, 0.0, 1.0, 0.0],
    [0.0, 0.0, 0.0, 1.0],
];

/// A solved grasp (numbers as the solver writes them: FK rounding, tiny costs) and a place
/// stage whose script failed.
fn sample() -> PlanTrajectory {
    let mut pose = IDENTITY;
    pose[0][0] = -3.33066907387547e-16;
    pose[0][3] = 0.4919000000000001;
    pose[2][2] = -1.0;
    PlanTrajectory {
        instruction: "put the red block on the green block".into(),
        world_from_base: IDENTITY,
        complete: false,
        stages: vec![
            StageTrajectory {
                name: "grasp red block".into(),
                status: StageStatus::Solved,
                waypoints: vec![
                    Waypoint {
                        pose,
                        gripper: GripperCommand::Hold,
                        joints: vec![0.0, -FRAC_PI_2, FRAC_PI_2],
                        velocity: vec![0.0, 0.0, 0.0],
                        acceleration: vec![0.0, 0.0, 0.0],
                        time: 0.0,
                    },
                    Waypoint {
                        pose: IDENTITY,
                        gripper: GripperCommand::Hold,
                        joints: vec![0.05, -1.53, 1.4],
                        velocity: vec![0.12, 0.08, -0.35],
                        acceleration: vec![0.0, -0.5, 1.25],
                        time: 0.9375,
                    },
                    Waypoint {
                        pose: IDENTITY,
                        gripper: GripperCommand::Close,
                        joints: vec![0.1, -1.5, 1.25],
                        velocity: vec![0.0, 0.0, 0.0],
                        acceleration: vec![0.0, 0.0, 0.0],
                        time: 1.875,
                    },
                ],
                report: StageReport {
                    costs: vec![
                        ConstraintCost {
                            function: "reach_red".into(),
                            role: ConstraintRole::Subgoal,
                            cost: 0.0,
                            satisfied: true,
                        },
                        ConstraintCost {
                            function: "level".into(),
                            role: ConstraintRole::Path,
                            cost: 1.2246467991473532e-16,
                            satisfied: true,
                        },
                    ],
                    min_collision_distance: Some(0.029353871804855),
                    ik: IkStatus::Ok,
                    subgoal_time_s: 0.254089656,
                    path_time_s: 0.043302429,
                    timing_time_s: 0.000412,
                    solve_time_s: 0.412014642,
                    evaluations: 242,
                    reason: None,
                },
            },
            StageTrajectory {
                name: "place on green block".into(),
                status: StageStatus::Error,
                waypoints: vec![],
                report: StageReport {
                    reason: Some("stage \"place on green block\": syntax error".into()),
                    ..StageReport::empty()
                },
            },
        ],
    }
}

#[test]
fn the_json_is_written_exactly_as_before() {
    let expected = include_str!("golden.json");
    let written = sample().to_json();
    assert_eq!(written, expected.trim_end(), "\n{written}");
    assert_eq!(PlanTrajectory::from_json(expected).unwrap(), sample());
}

/// A file written before waypoints carried velocities and accelerations (and reports the
/// timing's time) still reads: its waypoints are at rest, its timing took no time.
#[test]
fn files_without_the_motion_fields_still_read() {
    let mut old: serde_json::Value = serde_json::from_str(include_str!("golden.json")).unwrap();
    for stage in old["stages"].as_array_mut().unwrap() {
        for w in stage["waypoints"].as_array_mut().unwrap() {
            let w = w.as_object_mut().unwrap();
            assert!(w.remove("velocity").is_some() && w.remove("acceleration").is_some());
        }
        let report = stage["report"].as_object_mut().unwrap();
        assert!(report.remove("timing_time_s").is_some());
    }
    let read = PlanTrajectory::from_json(&old.to_string()).unwrap();
    let w = &read.stages[0].waypoints[1];
    assert!(w.velocity.is_empty() && w.acceleration.is_empty());
    assert_eq!(read.stages[0].report.timing_time_s, 0.0);
    assert_eq!(w.joints, vec![0.05, -1.53, 1.4]);
}

/// A value as its JSON text.
fn spell<T: serde::Serialize>(value: &T) -> String {
    serde_json::to_string(value).unwrap()
}

#[test]
fn every_status_and_command_has_its_documented_spelling() {
    assert_eq!(
        [
            StageStatus::Solved,
            StageStatus::Unsatisfied,
            StageStatus::Unreachable,
            StageStatus::Unsafe,
            StageStatus::Error,
        ]
        .map(|s| spell(&s)),
        [
            "\"solved\"",
            "\"unsatisfied\"",
            "\"unreachable\"",
            "\"unsafe\"",
            "\"error\""
        ]
    );
    assert_eq!(
        [
            GripperCommand::Open,
            GripperCommand::Close,
            GripperCommand::Hold
        ]
        .map(|g| spell(&g)),
        ["\"open\"", "\"close\"", "\"hold\""]
    );
    assert_eq!(
        [IkStatus::Ok, IkStatus::NoSolution, IkStatus::NotRun].map(|i| spell(&i)),
        ["\"ok\"", "\"no_solution\"", "\"not_run\""]
    );
}
