//! The URScript control program trex sends to the controller's secondary interface
//! (port 30002), and the register contract it shares with [`crate::UrRobot`] and the emulator.
//!
//! The program loops once per controller period (`servoj` and `sync()` both take one period):
//! when the sequence counter ([`SEQUENCE_REGISTER`]) changed, it reads the six joint targets
//! ([`TARGET_REGISTERS`]) and `servoj`s to them (lookahead 0.1 s, gain 300, as ur_rtde does);
//! when the counter has not changed for [`WATCHDOG_S`] after the first target, it `stopj`s and
//! reports [`STATE_WATCHDOG`] in [`STATE_REGISTER`]; a [`COMMAND_STOP`] in
//! [`COMMAND_REGISTER`] stops it the same way and reports [`STATE_STOPPED`].

/// `input_double_register_24..=29`: the joint targets, radians, base to wrist 3.
pub const TARGET_REGISTERS: std::ops::RangeInclusive<u32> = 24..=29;
/// `input_int_register_24`: the sequence counter, incremented with every target.
pub const SEQUENCE_REGISTER: u32 = 24;
/// `input_int_register_25`: the command ([`COMMAND_SERVO`], [`COMMAND_STOP`]).
pub const COMMAND_REGISTER: u32 = 25;
/// `output_int_register_24`: the program's state ([`STATE_RUNNING`] …).
pub const STATE_REGISTER: u32 = 24;
/// `output_int_register_25`: the last sequence number the program servoed to.
pub const SEEN_REGISTER: u32 = 25;

/// Command: follow the targets.
pub const COMMAND_SERVO: i32 = 1;
/// Command: stop the arm and end the program.
pub const COMMAND_STOP: i32 = 2;

/// State: no trex program has reported (the register's value before one runs).
pub const STATE_NONE: i32 = 0;
/// State: the program runs and waits for its first target.
pub const STATE_RUNNING: i32 = 1;
/// State: the program is servoing.
pub const STATE_SERVOING: i32 = 2;
/// State: the watchdog stopped the arm (no new target for [`WATCHDOG_S`]).
pub const STATE_WATCHDOG: i32 = 3;
/// State: stopped on [`COMMAND_STOP`].
pub const STATE_STOPPED: i32 = 4;

/// The watchdog's limit: seconds without a new target before the arm stops.
pub const WATCHDOG_S: f64 = 0.1;
/// `servoj`'s lookahead time, seconds (ur_rtde's default).
pub const LOOKAHEAD_S: f64 = 0.1;
/// `servoj`'s gain (ur_rtde's default).
pub const GAIN: f64 = 300.0;
/// `stopj`'s deceleration, rad/s².
pub const STOP_DECELERATION: f64 = 4.0;
/// The program's name (`def trex_servo():`).
pub const PROGRAM_NAME: &str = "trex_servo";

const TEMPLATE: &str = r#"def trex_servo():
  # trex control program: servo to the RTDE input registers, with a watchdog.
  # input_double_register_24..29: joint targets (rad); input_int_register_24: sequence
  # counter; input_int_register_25: command (1 servo, 2 stop); output_int_register_24:
  # state (1 running, 2 servoing, 3 watchdog stop, 4 stopped); output_int_register_25:
  # the sequence number servoed to.
  textmsg("trex: servo program started")
  write_output_integer_register({STATE}, 1)
  last = read_input_integer_register({SEQ})
  first = last
  idle = 0.0
  while True:
    if read_input_integer_register({CMD}) == 2:
      stopj({DECEL})
      write_output_integer_register({STATE}, 4)
      textmsg("trex: stopped on command")
      break
    end
    seq = read_input_integer_register({SEQ})
    if seq != last:
      last = seq
      idle = 0.0
      q = [read_input_float_register({Q0}), read_input_float_register({Q1}), read_input_float_register({Q2}), read_input_float_register({Q3}), read_input_float_register({Q4}), read_input_float_register({Q5})]
      write_output_integer_register({STATE}, 2)
      write_output_integer_register({SEEN}, seq)
      servoj(q, 0, 0, {PERIOD}, {LOOKAHEAD}, {GAIN})
    else:
      if last != first:
        idle = idle + {PERIOD}
        if idle >= {WATCHDOG}:
          stopj({DECEL})
          write_output_integer_register({STATE}, 3)
          textmsg("trex: watchdog: no new target for {WATCHDOG} s, stopped")
          break
        end
      end
      sync()
    end
  end
end
trex_servo()
"#;

/// The control program for a controller with period `period_s` (0.002 on e-Series, 0.008 on
/// CB3).
pub fn control_program(period_s: f64) -> String {
    let mut q = TARGET_REGISTERS;
    let mut next = || q.next().unwrap_or(0).to_string();
    let (q0, q1, q2, q3, q4, q5) = (next(), next(), next(), next(), next(), next());
    TEMPLATE
        .replace("{STATE}", &STATE_REGISTER.to_string())
        .replace("{SEEN}", &SEEN_REGISTER.to_string())
        .replace("{SEQ}", &SEQUENCE_REGISTER.to_string())
        .replace("{CMD}", &COMMAND_REGISTER.to_string())
        .replace("{Q0}", &q0)
        .replace("{Q1}", &q1)
        .replace("{Q2}", &q2)
        .replace("{Q3}", &q3)
        .replace("{Q4}", &q4)
        .replace("{Q5}", &q5)
        .replace("{PERIOD}", &format!("{period_s}"))
        .replace("{LOOKAHEAD}", &format!("{LOOKAHEAD_S}"))
        .replace("{GAIN}", &format!("{GAIN}"))
        .replace("{WATCHDOG}", &format!("{WATCHDOG_S}"))
        .replace("{DECEL}", &format!("{STOP_DECELERATION}"))
}

/// RTDE name of input double register `n`.
pub fn input_double(n: u32) -> String {
    format!("input_double_register_{n}")
}

/// RTDE name of input integer register `n`.
pub fn input_int(n: u32) -> String {
    format!("input_int_register_{n}")
}

/// RTDE name of output integer register `n`.
pub fn output_int(n: u32) -> String {
    format!("output_int_register_{n}")
}
