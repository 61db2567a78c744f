//! Log categories and the logger of an instance. Messages go to the master's callback (each front's `exports`
//! implements the sink for its standard's callback) through the [`LogSink`] trait, so that this module and the
//! models stay safe Rust.

use super::state::Standard;
use super::status::{Fault, FmiResult, Status};

/// The log categories every FMU declares in its description; `fmi2SetDebugLogging` filters by them.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LogCategory {
    Events,
    Warning,
    Discard,
    Error,
    Fatal,
    Calls,
}

impl LogCategory {
    pub const ALL: [LogCategory; 6] = [
        LogCategory::Events,
        LogCategory::Warning,
        LogCategory::Discard,
        LogCategory::Error,
        LogCategory::Fatal,
        LogCategory::Calls,
    ];

    /// The pseudo-category that switches all others at once.
    pub const LOG_ALL: &'static str = "logAll";

    pub fn name(self) -> &'static str {
        match self {
            LogCategory::Events => "logEvents",
            LogCategory::Warning => "logStatusWarning",
            LogCategory::Discard => "logStatusDiscard",
            LogCategory::Error => "logStatusError",
            LogCategory::Fatal => "logStatusFatal",
            LogCategory::Calls => "logCalls",
        }
    }

    /// The category's description in the description of `standard`, whose status names carry its prefix:
    /// "Calls that returned fmi3Warning".
    pub fn description(self, standard: Standard) -> String {
        let returned = |status: &str| format!("Calls that returned {}{status}", standard.prefix());
        match self {
            LogCategory::Events => "Model events: mode switches, the rider's hold, the rod turning over".into(),
            LogCategory::Warning => returned("Warning"),
            LogCategory::Discard => returned("Discard"),
            LogCategory::Error => returned("Error"),
            LogCategory::Fatal => returned("Fatal"),
            LogCategory::Calls => "Every FMI function call with its arguments".into(),
        }
    }

    fn bit(self) -> u32 {
        1 << self as u32
    }

    /// The category that reports a call which ended with `status`.
    pub fn for_status(status: Status) -> LogCategory {
        match status {
            Status::Warning => LogCategory::Warning,
            Status::Discard => LogCategory::Discard,
            Status::Fatal => LogCategory::Fatal,
            _ => LogCategory::Error,
        }
    }
}

/// Where an instance's messages go: the master's callbacks (its logger, and its `stepFinished` where it gave
/// one). Implemented at the C boundary.
pub trait LogSink: Send {
    fn log(&self, instance_name: &str, status: Status, category: &str, message: &str);

    /// Tell the master that a communication step finished with `status` (FMI 2.0, 2.1.5: "If a pointer to a
    /// function is provided, it must be called by the FMU after a completed communication step.").
    fn step_finished(&self, _status: Status) {}

    /// Whether `step_finished` tells anyone (the master gave a `stepFinished`): asked once, when the logger is
    /// made, so that a step reported to no one costs no call.
    fn reports_steps(&self) -> bool {
        false
    }
}

/// A sink that drops everything; used where no master is attached (tests of the generic layer).
pub struct NoSink;

impl LogSink for NoSink {
    fn log(&self, _: &str, _: Status, _: &str, _: &str) {}
}

/// The logger of one instance: the sink, the instance name it reports, and the enabled categories.
pub struct Logger {
    sink: Box<dyn LogSink>,
    instance_name: String,
    enabled: u32,
    /// `sink.reports_steps()`.
    reports_steps: bool,
    /// Whether errors and fatal errors reach the master whatever the categories enabled (FMI 2.0), or only where
    /// their category is (FMI 3.0: [`Logger::respecting_settings`]).
    errors_regardless: bool,
}

impl Logger {
    /// With `logging_on` every category is enabled; without it none is (see [`Logger::log`] for errors).
    pub fn new(sink: Box<dyn LogSink>, instance_name: String, logging_on: bool) -> Self {
        let reports_steps = sink.reports_steps();
        let mut logger = Logger { sink, instance_name, enabled: 0, reports_steps, errors_regardless: true };
        logger.reset(logging_on);
        logger
    }

    /// The logger of an FMI 3.0 instance, which logs nothing, errors included, in a category that is not enabled:
    /// FMI 3.0, 2.3.1: "If loggingOn = fmi3False, then any logging is disabled and the logMessage callback
    /// function must not be called by the FMU", and 2.2.4 asks for a message before a non-OK status "respecting
    /// the current logging settings".
    pub fn respecting_settings(mut self) -> Self {
        self.errors_regardless = false;
        self
    }

    pub fn reset(&mut self, logging_on: bool) {
        self.enabled = if logging_on { LogCategory::ALL.iter().map(|c| c.bit()).sum() } else { 0 };
    }

    pub fn instance_name(&self) -> &str {
        &self.instance_name
    }

    pub fn is_enabled(&self, category: LogCategory) -> bool {
        self.enabled & category.bit() != 0
    }

    /// `fmi2SetDebugLogging`: with no category named, switch all; otherwise switch the named ones. An unknown
    /// name is refused and nothing changes.
    pub fn set_debug_logging(&mut self, on: bool, categories: &[&str]) -> FmiResult {
        let mut mask = 0;
        if categories.is_empty() {
            mask = LogCategory::ALL.iter().map(|c| c.bit()).sum();
        }
        for name in categories {
            if *name == LogCategory::LOG_ALL {
                mask |= LogCategory::ALL.iter().map(|c| c.bit()).sum::<u32>();
                continue;
            }
            match LogCategory::ALL.iter().find(|c| c.name() == *name) {
                Some(c) => mask |= c.bit(),
                None => {
                    let known: Vec<&str> = LogCategory::ALL.iter().map(|c| c.name()).collect();
                    return Err(Fault::error(format!(
                        "unknown log category '{name}'; the categories are {} and {}",
                        known.join(", "),
                        LogCategory::LOG_ALL
                    )));
                }
            }
        }
        if on {
            self.enabled |= mask;
        } else {
            self.enabled &= !mask;
        }
        Ok(())
    }

    /// Send `message` to the master if its category is enabled (FMI 2.0, 2.1.5: the logger "should only be called
    /// for log categories that were enabled"). Errors and fatal errors always go: the standard expects the logger
    /// to have shown why a call returned fmi2Error or fmi2Fatal, and the master has no other way to learn it. An
    /// FMI 3.0 logger ([`Logger::respecting_settings`]) sends only the categories enabled.
    pub fn log(&self, status: Status, category: LogCategory, message: &str) {
        if self.is_enabled(category) || (self.errors_regardless && matches!(status, Status::Error | Status::Fatal)) {
            self.sink.log(&self.instance_name, status, category.name(), message);
        }
    }

    pub fn event(&self, message: &str) {
        self.log(Status::Ok, LogCategory::Events, message);
    }

    pub fn warning(&self, message: &str) {
        self.log(Status::Warning, LogCategory::Warning, message);
    }

    pub fn step_finished(&self, status: Status) {
        if self.reports_steps {
            self.sink.step_finished(status);
        }
    }
}
