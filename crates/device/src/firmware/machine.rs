//! The protocol's state machine as a pure function: what a command does in each state
//! (`docs/device-protocol.md`, "The device's state machine"). No IO, no device: the
//! [`super::Firmware`] carries out the [`Step`] it returns.

use sea_device_protocol::{Command, DeviceState};

/// What a command asks the firmware to do.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Step {
    /// Refused: the state does not allow it (`Refused { code: BadState, detail: command }`).
    Refuse,
    /// `idle` with settings -> `armed`.
    Arm,
    /// `armed` -> `running`: start the run of the settings (the device may still refuse them).
    Start,
    /// End the run (if any), power off, -> `idle` (settings kept).
    Disable,
    /// End the run, power off, -> `armed`.
    Stop,
    /// End the run, power off, unlatch the fault, forget the settings, -> `idle`.
    Reset,
}

/// The step of command `c` in `state`; `configured`: settings were accepted in `idle`.
pub fn on_command(state: DeviceState, configured: bool, c: Command) -> Step {
    use DeviceState::*;
    match (c, state) {
        (Command::Arm, Idle) if configured => Step::Arm,
        (Command::Enable, Armed) => Step::Start,
        (Command::Disable, Idle | Armed | Running) => Step::Disable,
        (Command::Stop, Running) => Step::Stop,
        (Command::Reset, _) => Step::Reset,
        _ => Step::Refuse,
    }
}

/// The state after a step that was carried out (`Start`: if the device started).
pub fn next_state(state: DeviceState, step: Step) -> DeviceState {
    use DeviceState::*;
    match step {
        Step::Refuse => state,
        Step::Arm | Step::Stop => Armed,
        Step::Start => Running,
        Step::Disable | Step::Reset => Idle,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use Command::*;
    use DeviceState::*;

    /// Every (state, configured, command): the step and the state after it.
    #[test]
    fn the_command_table() {
        #[rustfmt::skip]
        let table: &[(DeviceState, bool, Command, Step, DeviceState)] = &[
            (Idle,    false, Arm,     Step::Refuse,  Idle),
            (Idle,    true,  Arm,     Step::Arm,     Armed),
            (Idle,    true,  Enable,  Step::Refuse,  Idle),
            (Idle,    true,  Disable, Step::Disable, Idle),
            (Idle,    true,  Stop,    Step::Refuse,  Idle),
            (Idle,    false, Reset,   Step::Reset,   Idle),
            (Armed,   true,  Arm,     Step::Refuse,  Armed),
            (Armed,   true,  Enable,  Step::Start,   Running),
            (Armed,   true,  Disable, Step::Disable, Idle),
            (Armed,   true,  Stop,    Step::Refuse,  Armed),
            (Armed,   true,  Reset,   Step::Reset,   Idle),
            (Running, true,  Arm,     Step::Refuse,  Running),
            (Running, true,  Enable,  Step::Refuse,  Running),
            (Running, true,  Disable, Step::Disable, Idle),
            (Running, true,  Stop,    Step::Stop,    Armed),
            (Running, true,  Reset,   Step::Reset,   Idle),
            (Fault,   true,  Arm,     Step::Refuse,  Fault),
            (Fault,   true,  Enable,  Step::Refuse,  Fault),
            (Fault,   true,  Disable, Step::Refuse,  Fault),
            (Fault,   true,  Stop,    Step::Refuse,  Fault),
            (Fault,   true,  Reset,   Step::Reset,   Idle),
        ];
        for &(state, configured, c, step, after) in table {
            let got = on_command(state, configured, c);
            assert_eq!(got, step, "{state:?} {configured} {c:?}");
            assert_eq!(next_state(state, got), after, "{state:?} {c:?}");
        }
        // The settings only matter for Arm.
        for state in [Idle, Armed, Running, Fault] {
            for c in [Enable, Disable, Stop, Reset] {
                assert_eq!(on_command(state, true, c), on_command(state, false, c));
            }
        }
    }
}
