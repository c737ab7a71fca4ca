//! The UR back-end against the loopback controller emulator: the RTDE negotiation and
//! recipes, streaming a trajectory, the control program, faults, the watchdog, connection
//! errors, the gripper. Time bounds here are generous ("does not hang"), never figures.

use std::time::{Duration, Instant};
use trex_cell::{Grip, Robot, RobotError};
use trex_trajectory::{
    GripperCommand, PlanTrajectory, StageReport, StageStatus, StageTrajectory, Waypoint,
};
use trex_ur::emulator::{Emulator, EmulatorConfig, Fault};
use trex_ur::rtde::{RtdeClient, Type};
use trex_ur::{GripperChoice, OUTPUTS, UrAddress, UrConfig, UrError, UrRobot};

/// "Does not hang": every failure below must come well within this.
const BOUND: Duration = Duration::from_secs(5);

fn emulator() -> Emulator {
    Emulator::start(EmulatorConfig::default()).expect("emulator")
}

fn connect(emu: &Emulator) -> UrRobot {
    UrRobot::connect(&emu.address(), UrConfig::default()).expect("connect to the emulator")
}

/// Connects with no keep-alive: the control program's watchdog alone watches the host.
fn connect_without_keep_alive(emu: &Emulator) -> UrRobot {
    UrRobot::connect(
        &emu.address(),
        UrConfig {
            hold_limit: Duration::ZERO,
            ..UrConfig::default()
        },
    )
    .expect("connect to the emulator")
}

/// An address whose RTDE port is `port` (the others unused).
fn only_rtde(port: u16) -> UrAddress {
    UrAddress {
        rtde_port: port,
        ..UrAddress::new("127.0.0.1")
    }
}

fn waypoint(joints: Vec<f64>, time: f64, gripper: GripperCommand) -> Waypoint {
    Waypoint {
        pose: [
            [1.0, 0.0, 0.0, 0.0],
            [0.0, 1.0, 0.0, 0.0],
            [0.0, 0.0, 1.0, 0.0],
            [0.0, 0.0, 0.0, 1.0],
        ],
        gripper,
        joints,
        velocity: Vec::new(),
        acceleration: Vec::new(),
        time,
    }
}

/// Servos at the measured joints until an error or `BOUND`; the error and how long it took.
fn servo_until_error(robot: &mut UrRobot, mut each: impl FnMut(usize)) -> (RobotError, Duration) {
    let start = Instant::now();
    let mut k = 0;
    loop {
        each(k);
        k += 1;
        let q = robot.state().q;
        if let Err(e) = robot.servo(&q) {
            return (e, start.elapsed());
        }
        assert!(start.elapsed() < BOUND, "no error within {BOUND:?}");
    }
}

#[test]
fn negotiation_and_recipes() {
    let emu = Emulator::start(EmulatorConfig {
        inputs_in_use: vec!["input_int_register_30".into()],
        ..EmulatorConfig::default()
    })
    .expect("emulator");
    let a = emu.address();
    let mut rtde = RtdeClient::connect(&a.host, a.rtde_port, BOUND).expect("negotiate v2");
    let v = rtde.controller_version().expect("version");
    assert_eq!((v.major, v.minor), (5, 11));

    let unknown = rtde
        .setup_outputs(500.0, &["actual_q", "no_such_variable"])
        .expect_err("an unknown output");
    assert!(
        unknown.to_string().contains("no_such_variable"),
        "{unknown}"
    );
    assert!(unknown.to_string().contains("NOT_FOUND"), "{unknown}");

    let taken = rtde
        .setup_inputs(&["input_int_register_30"])
        .expect_err("an input in use");
    assert!(
        taken.to_string().contains("input_int_register_30"),
        "{taken}"
    );
    assert!(taken.to_string().contains("IN_USE"), "{taken}");

    let outputs = rtde.setup_outputs(500.0, &OUTPUTS).expect("outputs");
    assert_eq!(outputs.names.len(), OUTPUTS.len());
    let type_of = |n: &str| outputs.types[outputs.index(n).expect(n)];
    assert_eq!(type_of("timestamp"), Type::Double);
    assert_eq!(type_of("actual_q"), Type::Vector6d);
    assert_eq!(type_of("actual_TCP_pose"), Type::Vector6d);
    assert_eq!(type_of("robot_mode"), Type::Int32);
    assert_eq!(type_of("safety_mode"), Type::Int32);
    assert_eq!(type_of("runtime_state"), Type::Uint32);
    assert_eq!(type_of("speed_scaling"), Type::Double);
    let inputs = rtde
        .setup_inputs(&["input_double_register_24", "input_int_register_24"])
        .expect("inputs");
    assert_eq!(inputs.types, vec![Type::Double, Type::Int32]);
    assert_ne!(inputs.id, 0);

    rtde.start().expect("start");
    let first = rtde.receive(BOUND).expect("a data package");
    let t = |values: &[trex_ur::rtde::Value]| values[0].as_f64().expect("timestamp");
    let second = rtde.receive(BOUND).expect("another");
    assert!(t(&second) > t(&first), "the controller's clock advances");
    let q = first[1].as_vector6().expect("actual_q");
    assert_eq!(q, EmulatorConfig::default().initial_q);
    rtde.pause().expect("pause");

    let commands = emu.commands();
    assert_eq!(&commands[..2], b"Vv");
    assert!(
        commands.ends_with(b"OIOISP"),
        "{:?}",
        String::from_utf8_lossy(&commands)
    );
}

#[test]
fn streams_a_trajectory_and_sends_the_program() {
    let emu = emulator();
    let mut robot = connect(&emu);
    assert_eq!(robot.period_s(), 0.002);
    let q0 = EmulatorConfig::default().initial_q.to_vec();
    let mut q1 = q0.clone();
    q1[0] += 0.3;
    q1[5] -= 0.2;
    let mut q2 = q1.clone();
    q2[1] += 0.1;
    let trajectory = PlanTrajectory {
        instruction: "move".into(),
        world_from_base: waypoint(Vec::new(), 0.0, GripperCommand::Hold).pose,
        complete: true,
        stages: vec![StageTrajectory {
            name: "move".into(),
            status: StageStatus::Solved,
            waypoints: vec![
                waypoint(q0.clone(), 0.5, GripperCommand::Hold),
                waypoint(q1, 1.2, GripperCommand::Hold),
                waypoint(q2.clone(), 1.6, GripperCommand::Hold),
            ],
            report: StageReport::empty(),
        }],
    };
    let followed = trex_cell::follow(&mut robot, &trajectory);
    assert!(followed.completed, "{:?}", followed.events);
    // The emulated arm follows one period behind; two more periods settle it.
    for _ in 0..3 {
        let q = robot.state().q;
        robot.servo(&q).ok();
    }
    let end = emu.joints();
    for (a, b) in end.iter().zip(&q2) {
        assert!(
            (a - b).abs() < 1e-6,
            "the arm ended at {end:?}, the trajectory at {q2:?}"
        );
    }
    let measured = robot.state().q;
    for (a, b) in measured.iter().zip(&q2) {
        assert!((a - b).abs() < 1e-6, "state() reports {measured:?}");
    }
    let tcp = robot.tcp();
    let expected = trex_ur::emulator::ur5e_fk(&end);
    assert!((tcp.translation.vector - expected.translation.vector).norm() < 1e-9);

    let scripts = emu.scripts();
    assert_eq!(scripts.len(), 1);
    let s = &scripts[0];
    assert_eq!(s, robot.program());
    for needle in [
        "def trex_servo():",
        "read_input_float_register(24)",
        "read_input_float_register(29)",
        "read_input_integer_register(24)",
        "read_input_integer_register(25)",
        "servoj(q, 0, 0, 0.002, 0.1, 300)",
        "if idle >= 0.1:",
        "stopj(",
        "write_output_integer_register(24, 3)",
        "\ntrex_servo()\n",
    ] {
        assert!(s.contains(needle), "the program lacks {needle:?}:\n{s}");
    }
}

#[test]
fn protective_stop_mid_stream_is_an_error() {
    let emu = emulator();
    let mut robot = connect(&emu);
    let (e, _) = servo_until_error(&mut robot, |k| {
        if k == 50 {
            emu.inject(Fault::ProtectiveStop)
        }
    });
    match e {
        RobotError::Stopped(why) => assert!(why.contains("protective stop at t="), "{why}"),
        e => panic!("expected a stop, got {e}"),
    }
    // Latched: the next call says the same, at once.
    let q = robot.state().q;
    assert!(matches!(robot.servo(&q), Err(RobotError::Stopped(w)) if w.contains("protective")));
}

#[test]
fn emergency_stop_mid_stream_is_an_error() {
    let emu = emulator();
    let mut robot = connect(&emu);
    let (e, _) = servo_until_error(&mut robot, |k| {
        if k == 20 {
            emu.inject(Fault::EmergencyStop)
        }
    });
    assert!(
        matches!(&e, RobotError::Stopped(w) if w.contains("emergency stop at t=")),
        "{e}"
    );
}

#[test]
fn a_dropped_connection_is_an_error() {
    let emu = emulator();
    let mut robot = connect(&emu);
    let (e, took) = servo_until_error(&mut robot, |k| {
        if k == 20 {
            emu.inject(Fault::Disconnect)
        }
    });
    assert!(matches!(e, RobotError::Disconnected(_)), "{e}");
    assert!(took < BOUND);
}

#[test]
fn a_silent_controller_is_a_dropped_connection() {
    let emu = emulator();
    let mut robot = connect(&emu);
    let (e, _) = servo_until_error(&mut robot, |k| {
        if k == 20 {
            emu.inject(Fault::Silence)
        }
    });
    match e {
        RobotError::Disconnected(why) => assert!(why.contains("no data package"), "{why}"),
        e => panic!("expected a disconnection, got {e}"),
    }
}

#[test]
fn the_watchdog_stops_the_arm_when_targets_stop() {
    let emu = emulator();
    // No keep-alive: the control program's own watchdog.
    let mut robot = connect_without_keep_alive(&emu);
    for _ in 0..20 {
        let q = robot.state().q;
        robot.servo(&q).expect("servo");
    }
    assert!(emu.program_running());
    let start = Instant::now();
    while !emu.watchdog_fired() {
        assert!(start.elapsed() < BOUND, "the watchdog did not fire");
        std::thread::sleep(Duration::from_millis(10));
    }
    assert!(!emu.program_running());
    assert_eq!(emu.program_state(), trex_ur::script::STATE_WATCHDOG);
    let q = robot.state().q;
    match robot.servo(&q) {
        Err(RobotError::Stopped(why)) => assert!(why.contains("watchdog"), "{why}"),
        other => panic!("expected the watchdog's stop, got {other:?}"),
    }
}

#[test]
fn a_host_that_pauses_is_held_until_the_hold_limit_then_the_watchdog_stops_the_arm() {
    let emu = emulator();
    let hold = Duration::from_millis(600);
    let mut robot = UrRobot::connect(
        &emu.address(),
        UrConfig {
            hold_limit: hold,
            ..UrConfig::default()
        },
    )
    .expect("connect to the emulator");
    let mut q = robot.state().q;
    for _ in 0..20 {
        q[0] += 0.001;
        robot.servo(&q).expect("servo");
    }
    // A pause four times the watchdog's (the host perceiving and solving): the arm is held at
    // the last target and the next one is taken as if nothing happened.
    std::thread::sleep(Duration::from_millis(400));
    assert!(!emu.watchdog_fired(), "the watchdog stopped a held arm");
    assert!(emu.program_running());
    let held = emu.joints();
    assert!(
        (held[0] - q[0]).abs() < 1e-3,
        "held at {held:?}, last target {q:?}"
    );
    q[0] += 0.001;
    robot.servo(&q).expect("servo after the pause");
    // Silent past the hold limit: the keep-alive gives up and the watchdog stops the arm.
    let start = Instant::now();
    while !emu.watchdog_fired() {
        assert!(start.elapsed() < BOUND, "the watchdog did not fire");
        std::thread::sleep(Duration::from_millis(10));
    }
    assert!(
        start.elapsed() >= hold,
        "the watchdog fired {:?} after the host's last target, within the hold limit {hold:?}",
        start.elapsed()
    );
    match robot.servo(&q) {
        Err(RobotError::Stopped(why)) => {
            assert!(why.contains("watchdog") && why.contains("600 ms"), "{why}")
        }
        other => panic!("expected the watchdog's stop, got {other:?}"),
    }
}

#[test]
fn speed_scaling_is_a_notice() {
    let emu = emulator();
    let mut robot = connect(&emu);
    emu.inject(Fault::SpeedScaling(0.5));
    let start = Instant::now();
    let notice = loop {
        let q = robot.state().q;
        let notices = robot.servo(&q).expect("servo goes on under speed scaling");
        if let Some(n) = notices
            .into_iter()
            .find(|n| n.what.contains("speed scaling 50%"))
        {
            break n;
        }
        assert!(start.elapsed() < BOUND, "no notice");
    };
    assert!(notice.time_s > 0.0);
}

#[test]
fn jumps_and_fast_targets_are_refused() {
    let emu = emulator();
    let mut robot = connect(&emu);
    let mut q = robot.state().q;
    q[2] += 0.5;
    assert!(matches!(robot.servo(&q), Err(RobotError::Refused(w)) if w.contains("jump")));
    let mut q = robot.state().q;
    q[0] += 0.01; // 5 rad/s over one 2 ms period
    assert!(matches!(robot.servo(&q), Err(RobotError::Refused(w)) if w.contains("--max-speed")));
    assert!(matches!(
        robot.servo(&[0.0; 5]),
        Err(RobotError::Refused(_))
    ));
    // Refusals move nothing and keep the robot usable.
    let q = robot.state().q;
    robot.servo(&q).expect("a target where the arm is");
}

#[test]
fn stop_stops_the_program() {
    let emu = emulator();
    let mut robot = connect(&emu);
    let q = robot.state().q;
    robot.servo(&q).expect("servo");
    robot.stop();
    let start = Instant::now();
    while emu.program_running() {
        assert!(start.elapsed() < BOUND, "the program still runs");
        std::thread::sleep(Duration::from_millis(5));
    }
    assert_eq!(emu.program_state(), trex_ur::script::STATE_STOPPED);
    assert!(matches!(robot.servo(&q), Err(RobotError::Stopped(_))));
}

#[test]
fn the_gripper_closes_on_an_object_and_on_nothing() {
    let emu = Emulator::start(EmulatorConfig {
        object_width_m: Some(0.04),
        ..EmulatorConfig::default()
    })
    .expect("emulator");
    // No keep-alive: the arm is held by the gripper's own loop.
    let mut robot = connect_without_keep_alive(&emu);
    match robot.close_gripper().expect("close") {
        Grip::Holding {
            object: None,
            width_m,
        } => assert!((width_m - 0.04).abs() < 0.001, "held {width_m} m"),
        g => panic!("expected holding, got {g:?}"),
    }
    assert_eq!(robot.open_gripper().expect("open"), None);
    assert!(emu.gripper_position() < 0.5);
    emu.set_object(None);
    assert_eq!(robot.close_gripper().expect("close"), Grip::Empty);
    let lines = emu.gripper_commands();
    for line in [
        "SET ACT 1",
        "SET POS 255",
        "SET GTO 1",
        "SET POS 0",
        "GET OBJ",
        "GET POS",
    ] {
        assert!(lines.iter().any(|l| l == line), "no {line:?} in {lines:?}");
    }
    // The arm was held through the gripper's motion: the watchdog never fired.
    assert!(!emu.watchdog_fired());
    let q = robot.state().q;
    robot.servo(&q).expect("still servoing");
}

#[test]
fn a_refused_connection_names_host_and_port_fast() {
    let port = {
        let l = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
        l.local_addr().expect("addr").port()
    };
    let start = Instant::now();
    let e = UrRobot::connect(&only_rtde(port), UrConfig::default())
        .err()
        .expect("nothing listens");
    assert!(start.elapsed() < BOUND);
    let text = e.to_string();
    assert!(text.contains(&format!("127.0.0.1:{port}")), "{text}");
    assert!(text.contains("cannot connect"), "{text}");
}

#[test]
fn a_port_that_never_answers_times_out_with_its_name() {
    // Accepted by the kernel's backlog, never read: the negotiation's answer never comes.
    let l = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
    let port = l.local_addr().expect("addr").port();
    let start = Instant::now();
    let e = UrRobot::connect(&only_rtde(port), UrConfig::default())
        .err()
        .expect("no answer");
    assert!(start.elapsed() < BOUND);
    let text = e.to_string();
    assert!(text.contains(&format!("127.0.0.1:{port}")), "{text}");
    assert!(text.contains("no answer to 'V'"), "{text}");
    drop(l);
}

#[test]
fn not_in_remote_control_is_a_clear_error() {
    let emu = Emulator::start(EmulatorConfig {
        remote_control: false,
        ..EmulatorConfig::default()
    })
    .expect("emulator");
    let start = Instant::now();
    let e = UrRobot::connect(&emu.address(), UrConfig::default())
        .err()
        .expect("the program does not start");
    assert!(start.elapsed() < BOUND);
    assert!(matches!(e, UrError::NotReady(_)), "{e}");
    assert!(e.to_string().contains("remote control"), "{e}");
    assert_eq!(emu.scripts().len(), 1, "the script was sent");
}

#[test]
fn a_powered_off_arm_is_a_clear_error() {
    let emu = Emulator::start(EmulatorConfig {
        robot_mode: 3,
        ..EmulatorConfig::default()
    })
    .expect("emulator");
    let e = UrRobot::connect(&emu.address(), UrConfig::default())
        .err()
        .expect("not running");
    assert!(e.to_string().contains("POWER_OFF"), "{e}");
    assert!(
        emu.scripts().is_empty(),
        "nothing is sent to an arm that is not running"
    );
}

#[test]
fn a_missing_gripper_names_its_port() {
    let emu = emulator();
    let mut address = emu.address();
    address.gripper_port = {
        let l = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
        l.local_addr().expect("addr").port()
    };
    let e = UrRobot::connect(&address, UrConfig::default())
        .err()
        .expect("no gripper");
    assert!(matches!(e, UrError::Gripper(_)), "{e}");
    assert!(
        e.to_string()
            .contains(&format!(":{}", address.gripper_port)),
        "{e}"
    );
    // Without a gripper configured the arm still connects.
    let config = UrConfig {
        gripper: GripperChoice::None,
        ..UrConfig::default()
    };
    let mut robot = UrRobot::connect(&address, config).expect("no gripper configured");
    assert_eq!(robot.close_gripper().expect("close"), Grip::Empty);
}

#[test]
fn addresses_parse() {
    let a = UrAddress::parse("ur://192.168.1.10").expect("plain");
    assert_eq!(
        (a.rtde_port, a.script_port, a.gripper_port),
        (30004, 30002, 63352)
    );
    let a = UrAddress::parse("ur://127.0.0.1?rtde=1&script=2&gripper=3").expect("ports");
    assert_eq!(
        (a.host.as_str(), a.rtde_port, a.script_port, a.gripper_port),
        ("127.0.0.1", 1, 2, 3)
    );
    assert!(UrAddress::parse("tcp://x").is_err());
    assert!(UrAddress::parse("ur://x?rtde=70000").is_err());
    assert!(UrAddress::parse("ur://x?speed=1").is_err());
    assert_eq!(UrAddress::parse(&a.to_string()).expect("round trip"), a);
}
