//! A listing's frames: the topic's messages in log-time order, each to be read when it is
//! analysed, and what could not be read as error frames.

use super::{BagMessage, Entry, Found, Lister, ReadAt};
use rgs_frames::{DeferredPayload, Frame, Payload, Refusal, SourceError};

impl<R: ReadAt> Lister<'_, R> {
    /// The frames, in log-time order (file order for equal times; parts of the bag lost
    /// without a time last).
    pub(super) fn frames(mut self, camera: &str) -> Result<Vec<Frame>, SourceError> {
        if let Some(message) = self.not_images.take() {
            return Err(SourceError::Message {
                path: self.path.to_path_buf(),
                topic: self.topic.to_string(),
                index: 0,
                message,
            });
        }
        if self.messages() == 0 {
            return Err(match self.found.first() {
                Some(Found {
                    entry: Entry::Lost(why),
                    ..
                }) => SourceError::Mcap {
                    path: self.path.to_path_buf(),
                    message: why.clone(),
                },
                _ => SourceError::NoTopic {
                    path: self.path.to_path_buf(),
                    topic: self.topic.to_string(),
                    available: self.topics.into_iter().collect::<Vec<_>>().join(", "),
                },
            });
        }
        self.found.sort_by_key(|f| f.log_time.unwrap_or(u64::MAX));
        let mut frames = Vec::with_capacity(self.found.len());
        let mut index = 0;
        let name = |index: Option<usize>| match index {
            Some(i) => format!("{}#{}@{i}", self.path.display(), self.topic),
            None => format!("{}#{}", self.path.display(), self.topic),
        };
        let when = |t: Option<u64>| match t {
            Some(t) => format!(" (log time {} ms)", t / 1_000_000),
            None => String::new(),
        };
        for f in self.found {
            let log_ms = f.log_time.map(|t| (t / 1_000_000) as i64);
            let (source, timestamp_ms, payload) = match f.entry {
                Entry::Message {
                    at,
                    len,
                    kind,
                    stamp_ms,
                } => {
                    index += 1;
                    (
                        name(Some(index - 1)),
                        if stamp_ms > 0 { Some(stamp_ms) } else { log_ms },
                        Payload::Deferred(DeferredPayload::new(BagMessage {
                            path: self.path.to_path_buf(),
                            at,
                            len,
                            kind,
                            limits: self.limits,
                        })),
                    )
                }
                Entry::Damaged(why) => {
                    index += 1;
                    let reason = format!("message {}{}: {why}", index - 1, when(f.log_time));
                    (name(Some(index - 1)), log_ms, unreadable(reason))
                }
                Entry::Lost(why) => (name(None), log_ms, unreadable(why)),
            };
            frames.push(Frame {
                camera: camera.to_string(),
                source,
                timestamp_ms,
                gps: None,
                capture_basis: None,
                payload,
            });
        }
        Ok(frames)
    }
}

fn unreadable(reason: String) -> Payload {
    Payload::Refused {
        reason: Refusal::Unreadable { reason },
    }
}
