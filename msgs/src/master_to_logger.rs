//! Messages from the coupling master to the logger.

use crate::{Message, WireError};
use serde::{Deserialize, Serialize};

/// One message of the run as the master sent or accepted it: its key below
/// the run's root (`master_to_vehicle/cars-1-10/advance`) and its bytes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Record {
    pub topic: String,
    pub data: Vec<u8>,
}

/// The master's messages of one stretch of the run (a coupling window or a
/// few), in the order it sent or used them; the last journal holds the End.
/// One message per stretch keeps the logger off the vehicles' critical path.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Journal {
    pub protocol: u32,
    pub records: Vec<Record>,
}

impl Message for Journal {
    const NAME: &'static str = "Journal";
    const LAYOUT: &'static str = "protocol u32, records Vec<Record { topic String, data Vec<u8> }>";
    fn protocol(&self) -> u32 {
        self.protocol
    }
    fn check(&self) -> Result<(), WireError> {
        Ok(())
    }
}
