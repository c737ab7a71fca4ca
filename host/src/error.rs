//! What kind of failure an error is: the caller's input, or the run. The command line turns
//! the kind into its exit status (README, "Exit status"); an embedding program can use it to
//! decide whether to show the error to the user or to retry.

use std::error::Error;

/// The two kinds of failure.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ErrorKind {
    /// Bad usage or bad input: a file, field, flag or tool name at fault (exit status 2).
    BadInput,
    /// The run failed: a plugin, the VLM, the disk (exit status 1).
    Runtime,
}

impl ErrorKind {
    /// The command line's exit status for this kind.
    pub fn exit_code(self) -> u8 {
        match self {
            ErrorKind::BadInput => 2,
            ErrorKind::Runtime => 1,
        }
    }
}

/// The kind of `error`: decided by the outermost error in its chain whose type says, so that
/// context added around an error keeps its kind; an error no type here knows (an I/O error,
/// say) is a runtime failure.
pub fn kind_of(error: &(dyn Error + 'static)) -> ErrorKind {
    let mut next = Some(error);
    while let Some(e) = next {
        if let Some(kind) = own_kind(e) {
            return kind;
        }
        next = e.source();
    }
    ErrorKind::Runtime
}

fn bad_input_if(bad: bool) -> Option<ErrorKind> {
    Some(if bad {
        ErrorKind::BadInput
    } else {
        ErrorKind::Runtime
    })
}

/// The kind this error's own type decides, if it decides one.
fn own_kind(e: &(dyn Error + 'static)) -> Option<ErrorKind> {
    use crate::registry::{RegistryError, discover};
    if let Some(e) = e.downcast_ref::<RegistryError>() {
        return bad_input_if(e.is_bad_input());
    }
    if let Some(e) = e.downcast_ref::<crate::pipeline::PipelineError>() {
        return bad_input_if(e.is_bad_input());
    }
    if let Some(e) = e.downcast_ref::<crate::planner::PlanningError>() {
        return bad_input_if(e.is_bad_input());
    }
    if let Some(e) = e.downcast_ref::<trex_bag::BagError>() {
        return bad_input_if(e.is_bad_input());
    }
    if let Some(e) = e.downcast_ref::<trex_cog::VlmError>() {
        return bad_input_if(matches!(e, trex_cog::VlmError::Config(_)));
    }
    let bad_input = e.is::<discover::NotFound>()
        || e.is::<crate::tasks::TaskError>()
        || e.is::<crate::solve::SolveCommandError>()
        || e.is::<trex_frame::FrameError>()
        || e.is::<trex_sim::SceneError>()
        || e.is::<trex_plan::PlanError>()
        || e.is::<trex_cog::PromptError>();
    bad_input.then_some(ErrorKind::BadInput)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, thiserror::Error)]
    #[error("while doing it")]
    struct Context(#[source] trex_frame::FrameError);

    #[test]
    fn the_outermost_error_that_knows_decides() {
        let frame = trex_frame::FrameError::NoDir("f".into());
        assert_eq!(kind_of(&frame), ErrorKind::BadInput);
        assert_eq!(kind_of(&Context(frame)), ErrorKind::BadInput);
        let io = std::io::Error::other("disk full");
        assert_eq!(kind_of(&io), ErrorKind::Runtime);
        let write = crate::pipeline::PipelineError::Write {
            path: "out/report.json".into(),
            source: Box::new(io),
        };
        assert_eq!(kind_of(&write), ErrorKind::Runtime);
        assert_eq!(ErrorKind::BadInput.exit_code(), 2);
    }
}
