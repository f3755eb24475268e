//! Frame sources the survey loop opens besides a folder or a list file (those are in
//! `rgs-frames`): a watched folder in live mode ([`watch`]: the same acceptance rules as a
//! folder, on the OS's file events or by polling), and recorded ROS 2 bags in MCAP
//! ([`mcap`]: `sensor_msgs/msg/CompressedImage` and `sensor_msgs/msg/Image`, CDR-encoded),
//! whose messages are read one at a time when their frame is analysed; and cameras' RTSP
//! streams ([`rtsp`]: H.264 decoded in-process, the newest frame wins, reconnected with
//! backoff).

mod bag;
mod cdr;
pub mod rtsp;
pub mod watch;

pub use bag::{BagMessage, mcap};
pub use cdr::{FrameLimits, encode_compressed_image, encode_image};
pub use watch::{WATCH_POLL_ENV, Watch, WatchBackend};
