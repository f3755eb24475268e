//! Why a camera stream could not connect or a picture could not be decoded (the words go to
//! the stream's status, `/healthz` and the log; credentials are never in them).

/// A stream's connection or decoding error.
#[derive(Debug, thiserror::Error)]
pub enum StreamError {
    /// The profile's URL does not parse.
    #[error("not a URL: {0}")]
    Url(#[from] url::ParseError),
    /// The RTSP exchange failed (retina's words, the URL's credentials taken out).
    #[error("{0}")]
    Rtsp(String),
    /// The stream has no H.264 video.
    #[error("the stream offers no H.264 video (it offers: {0})")]
    NoH264(String),
    /// OpenH264 refused to start or to decode an access unit.
    #[error("{0}")]
    Decoder(#[from] openh264::Error),
    /// A picture over the classifier's pixel limit.
    #[error("a {width} x {height} picture is over classifier.frame_limits.max_pixels ({max})")]
    TooLarge {
        /// Its width.
        width: usize,
        /// Its height.
        height: usize,
        /// The limit.
        max: u64,
    },
    /// A picture dimension over what a frame holds.
    #[error("a picture dimension of {0} pixels is over 2^32")]
    Dimension(usize),
}
