//! `GET /healthz` and `GET /readyz`.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// `GET /healthz` and `GET /readyz`.
#[derive(Clone, Debug, Serialize, Deserialize, ToSchema)]
pub struct HealthBody {
    /// `ok`, `ready`, `shutting_down` or `storage_unwritable`.
    pub status: HealthStatus,
}

/// What a health route reports.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum HealthStatus {
    /// `GET /healthz`: the process answers.
    Ok,
    /// `GET /readyz`: maps loaded, the data dir writable, not shutting down.
    Ready,
    /// `GET /readyz` (503): the service is shutting down.
    ShuttingDown,
    /// `GET /readyz` (503): a file cannot be written in the data dir.
    StorageUnwritable,
}

impl From<HealthStatus> for HealthBody {
    fn from(status: HealthStatus) -> Self {
        Self { status }
    }
}
