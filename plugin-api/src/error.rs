//! Typed errors a plugin returns to the host.

use abi_stable::{
    StableAbi,
    std_types::{ROption, RString},
};
use std::fmt;

/// What kind of failure a [`PluginError`] reports. The host treats them differently:
/// `BadInput` and `NotFound` are the caller's problem (exit status 2 / a re-plan), `Internal`
/// is the plugin's.
#[repr(u8)]
#[derive(StableAbi, Clone, Copy, Debug, PartialEq, Eq)]
pub enum ErrorKind {
    /// The request cannot be served as given: empty frame, missing objects, bad config.
    BadInput,
    /// The input was fine but an object asked for is not in the scene (or the fit is too poor
    /// to trust). Never answer with a guess instead.
    NotFound,
    /// The plugin itself failed: a bug, a panic, a model server that is down.
    Internal,
}

impl ErrorKind {
    /// The kind's name as it appears in error messages: `bad input`, `not found`, `internal`.
    pub fn as_str(self) -> &'static str {
        match self {
            ErrorKind::BadInput => "bad input",
            ErrorKind::NotFound => "not found",
            ErrorKind::Internal => "internal",
        }
    }
}

/// The error type of every plugin entry point.
#[repr(C)]
#[derive(StableAbi, Clone, Debug, PartialEq)]
pub struct PluginError {
    /// What kind of failure this is; decides how the host reacts.
    pub kind: ErrorKind,
    /// What went wrong, in words, for a person to read.
    pub message: RString,
    /// The object the error is about, when there is one.
    pub object: ROption<RString>,
}

impl PluginError {
    /// An error of `kind` with `message`, about no particular object.
    pub fn new(kind: ErrorKind, message: impl Into<String>) -> Self {
        PluginError {
            kind,
            message: RString::from(message.into()),
            object: ROption::RNone,
        }
    }

    /// A [`ErrorKind::BadInput`] error: the request cannot be served as given.
    pub fn bad_input(message: impl Into<String>) -> Self {
        Self::new(ErrorKind::BadInput, message)
    }

    /// `object` was not found in the scene; `message` says why (e.g. "no red pixels").
    pub fn not_found(object: &str, message: impl Into<String>) -> Self {
        Self::new(ErrorKind::NotFound, message).for_object(object)
    }

    /// An [`ErrorKind::Internal`] error: the plugin itself failed.
    pub fn internal(message: impl Into<String>) -> Self {
        Self::new(ErrorKind::Internal, message)
    }

    /// Attaches the object the error is about (builder style); replaces any earlier one.
    pub fn for_object(mut self, object: &str) -> Self {
        self.object = ROption::RSome(RString::from(object));
        self
    }

    /// The object the error is about, if one was attached.
    pub fn object(&self) -> Option<&str> {
        self.object.as_ref().map(|s| s.as_str()).into_option()
    }
}

impl fmt::Display for PluginError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.object() {
            Some(object) => write!(f, "{} ({object}): {}", self.kind.as_str(), self.message),
            None => write!(f, "{}: {}", self.kind.as_str(), self.message),
        }
    }
}

impl std::error::Error for PluginError {}
