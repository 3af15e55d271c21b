//! Files in and out: OpenSim and CSV time series (read and write), the simulation's input
//! files, and atomic writing.

pub mod atomic;
pub mod inputs;
pub mod lock;
pub mod opensim;
pub mod table;

pub use atomic::{persist, temp_path, write_atomic};
pub use inputs::{read_controls, read_heelstrike, ControlsFile, HeelStrike};
pub use opensim::TimeSeries;
pub use table::Table;
