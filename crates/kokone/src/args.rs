//! Argument groups that several commands share, declared once.

use clap::{Args, ValueEnum};
use kokone_ssc32::PortSpec;
use kokone_ssc32::transport::FlowControl;

/// Serial flow control.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum FlowArg {
    /// No flow control (what the SSC-32 itself does).
    None,
    /// XON/XOFF (the thesis' setting).
    Software,
    /// RTS/CTS.
    Hardware,
}

impl From<FlowArg> for FlowControl {
    fn from(f: FlowArg) -> Self {
        match f {
            FlowArg::None => FlowControl::None,
            FlowArg::Software => FlowControl::Software,
            FlowArg::Hardware => FlowControl::Hardware,
        }
    }
}

/// Where a command's bytes go.
#[derive(Debug, Clone, Args)]
pub struct PortArgs {
    /// Serial device of a real SSC-32 (115200 baud, 8N1); the session runs in real time.
    #[arg(long, value_name = "PATH", conflicts_with_all = ["pty_emulator", "no_port", "mock"])]
    pub port: Option<String>,
    /// Run the SSC-32 emulator on a pseudo-terminal in real time and drive it through the
    /// serial code (instead of the in-memory emulator on a virtual clock).
    #[arg(long, conflicts_with_all = ["no_port", "mock"])]
    pub pty_emulator: bool,
    /// Send nothing: plan, solve and encode only.
    #[arg(long, conflicts_with = "mock")]
    pub no_port: bool,
    /// Send to an in-memory mock port that records the bytes and answers `Q` with `.`.
    #[arg(long)]
    pub mock: bool,
    /// Serial flow control (with --port or --pty-emulator).
    #[arg(long, value_enum, default_value = "none")]
    pub flow_control: FlowArg,
}

impl PortArgs {
    /// The port asked for, `default` if none was; `None` for `--no-port`.
    pub fn spec(&self, default: PortSpec) -> Option<PortSpec> {
        let flow_control = FlowControl::from(self.flow_control);
        if self.no_port {
            None
        } else if self.mock {
            Some(PortSpec::Mock)
        } else if let Some(path) = &self.port {
            Some(PortSpec::Serial { path: path.clone(), flow_control })
        } else if self.pty_emulator {
            Some(PortSpec::PtyEmulator { flow_control })
        } else {
            Some(match default {
                PortSpec::PtyEmulator { .. } => PortSpec::PtyEmulator { flow_control },
                other => other,
            })
        }
    }
}
