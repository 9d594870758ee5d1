//! Job workers: claim with a lease, heartbeat, run the fit on the CPU pool, write the model.
//!
//! (Skeleton: the jobs helper completes this module.)

use tokio::sync::watch;

use crate::app::App;

impl App {
    /// Starts the workers; they stop claiming when `shutdown` turns true and release or finish
    /// the jobs they hold.
    pub fn start_workers(&self, shutdown: watch::Receiver<bool>) -> tokio::task::JoinHandle<()> {
        let _ = shutdown;
        tokio::spawn(async {})
    }
}
