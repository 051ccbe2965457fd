//! A viewer of the live view: the client side of the Foxglove WebSocket protocol
//! (`foxglove.sdk.v1`) as far as a viewer that only watches needs it. Connects, reads the
//! server's `serverInfo` and channel advertisements, subscribes to every channel, and reads
//! `messageData` frames. The monitor's own tests check the served protocol with it, and the
//! latency benchmark loads a running supervisor's live view with viewers made of it.
//!
//! A synchronous client (tungstenite, the SDK's own WebSocket library) with a read timeout:
//! a viewer is a thread that blocks on its socket, never a part of the monitor's runtime.

use std::collections::BTreeMap;
use std::net::TcpStream;
use std::time::{Duration, Instant};

use serde_json::Value;
use thiserror::Error;
use tungstenite::client::IntoClientRequest;
use tungstenite::stream::MaybeTlsStream;
use tungstenite::{Message, WebSocket};

/// The subprotocol the monitor serves (Foxglove's current one).
pub const SUBPROTOCOL: &str = "foxglove.sdk.v1";

/// Why a viewer could not connect or read.
#[derive(Debug, Error)]
pub enum ViewerError {
    /// The connection or a read failed.
    #[error("viewer of {url}: {source}")]
    Socket {
        /// The server.
        url: String,
        /// Why.
        source: Box<tungstenite::Error>,
    },
    /// The server spoke something else than the protocol.
    #[error("viewer of {url}: {detail}")]
    Protocol {
        /// The server.
        url: String,
        /// What was wrong.
        detail: String,
    },
    /// Nothing arrived in time.
    #[error("viewer of {url}: no {what} within {within:?}")]
    Timeout {
        /// The server.
        url: String,
        /// What was awaited.
        what: &'static str,
        /// How long.
        within: Duration,
    },
}

/// A channel the server advertised.
#[derive(Debug, Clone, PartialEq)]
pub struct Channel {
    /// Its topic (`/tipguard/status`, ...).
    pub topic: String,
    /// The message encoding (`json`).
    pub encoding: String,
    /// The schema encoding (`jsonschema`).
    pub schema_encoding: String,
    /// The schema, parsed.
    pub schema: Value,
}

/// One `messageData` frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Data {
    /// The subscription id (this viewer subscribes each channel under its channel id).
    pub subscription: u32,
    /// The log time (ns since the Unix epoch: the monitor serves wall-clock times).
    pub log_time: u64,
    /// The payload (JSON text for the monitor's channels).
    pub payload: Vec<u8>,
}

/// A connected viewer.
pub struct Viewer {
    url: String,
    socket: WebSocket<MaybeTlsStream<TcpStream>>,
}

impl Viewer {
    /// Connects to `ws://host:port` with the `foxglove.sdk.v1` subprotocol; reads block at
    /// most `read_timeout` (then [`Viewer::next_data`] returns `None`).
    ///
    /// # Errors
    /// [`ViewerError`]: no connection, or the server did not accept the subprotocol.
    pub fn connect(host: &str, port: u16, read_timeout: Duration) -> Result<Viewer, ViewerError> {
        let url = format!("ws://{host}:{port}");
        let socket_error = |e: tungstenite::Error| ViewerError::Socket {
            url: url.clone(),
            source: Box::new(e),
        };
        let mut request = url.as_str().into_client_request().map_err(socket_error)?;
        request.headers_mut().insert(
            "Sec-WebSocket-Protocol",
            tungstenite::http::HeaderValue::from_static(SUBPROTOCOL),
        );
        let (socket, response) = tungstenite::connect(request).map_err(socket_error)?;
        let accepted = response
            .headers()
            .get("sec-websocket-protocol")
            .and_then(|v| v.to_str().ok());
        if accepted != Some(SUBPROTOCOL) {
            return Err(ViewerError::Protocol {
                url,
                detail: format!("the server accepted subprotocol {accepted:?}"),
            });
        }
        if let MaybeTlsStream::Plain(stream) = socket.get_ref() {
            stream
                .set_read_timeout(Some(read_timeout))
                .map_err(|e| socket_error(tungstenite::Error::Io(e)))?;
        }
        Ok(Viewer { url, socket })
    }

    /// The next text (JSON) message, within `within`.
    ///
    /// # Errors
    /// [`ViewerError`]: a failed read, a message that is not JSON, or none in time.
    pub fn next_json(&mut self, within: Duration) -> Result<Value, ViewerError> {
        let start = Instant::now();
        while start.elapsed() < within {
            if let Some(Message::Text(text)) = self.read()? {
                return serde_json::from_str(&text).map_err(|e| ViewerError::Protocol {
                    url: self.url.clone(),
                    detail: format!("a text message that is not JSON: {e}"),
                });
            }
        }
        Err(ViewerError::Timeout {
            url: self.url.clone(),
            what: "text message",
            within,
        })
    }

    /// Reads the `serverInfo` and the advertisements until `channels` channels are known,
    /// then subscribes to all of them (each under its channel id). Returns the server info
    /// and the channels by id.
    ///
    /// # Errors
    /// [`ViewerError`]: a failed read or send, a first message that is not `serverInfo`, or
    /// too few channels within `within`.
    pub fn subscribe_all(
        &mut self,
        channels: usize,
        within: Duration,
    ) -> Result<(Value, BTreeMap<u64, Channel>), ViewerError> {
        let start = Instant::now();
        let left = || within.saturating_sub(start.elapsed());
        let info = self.next_json(left())?;
        if info["op"] != "serverInfo" {
            return Err(self.protocol(format!("a first message that is not serverInfo: {info}")));
        }
        let mut advertised = BTreeMap::new();
        while advertised.len() < channels {
            let message = self.next_json(left())?;
            if message["op"] != "advertise" {
                continue;
            }
            for c in message["channels"].as_array().into_iter().flatten() {
                let text = |key: &str| c[key].as_str().unwrap_or_default().to_owned();
                let id = c["id"]
                    .as_u64()
                    .ok_or_else(|| self.protocol(format!("a channel without an id: {c}")))?;
                let schema = serde_json::from_str(c["schema"].as_str().unwrap_or_default())
                    .map_err(|e| self.protocol(format!("channel {id}'s schema: {e}")))?;
                advertised.insert(
                    id,
                    Channel {
                        topic: text("topic"),
                        encoding: text("encoding"),
                        schema_encoding: text("schemaEncoding"),
                        schema,
                    },
                );
            }
        }
        let subscriptions: Vec<Value> = advertised
            .keys()
            .map(|&id| serde_json::json!({ "id": id, "channelId": id }))
            .collect();
        let subscribe = serde_json::json!({ "op": "subscribe", "subscriptions": subscriptions });
        self.socket
            .send(Message::Text(subscribe.to_string().into()))
            .map_err(|e| self.socket_error(e))?;
        Ok((info, advertised))
    }

    /// The next `messageData` frame, or `None` when the read timed out (other frames are
    /// skipped).
    ///
    /// # Errors
    /// [`ViewerError`]: a failed read, or a binary frame too short for its header.
    pub fn next_data(&mut self) -> Result<Option<Data>, ViewerError> {
        loop {
            match self.read()? {
                None => return Ok(None),
                Some(Message::Binary(data)) if data.first() == Some(&1) => {
                    // messageData: opcode 1, subscription id (u32 LE), log time (u64 LE), payload.
                    if data.len() < 13 {
                        return Err(self.protocol(format!("a messageData of {} bytes", data.len())));
                    }
                    let le32 = [data[1], data[2], data[3], data[4]];
                    let mut le64 = [0u8; 8];
                    le64.copy_from_slice(&data[5..13]);
                    return Ok(Some(Data {
                        subscription: u32::from_le_bytes(le32),
                        log_time: u64::from_le_bytes(le64),
                        payload: data[13..].to_vec(),
                    }));
                }
                Some(_) => {}
            }
        }
    }

    /// One frame, or `None` on the read timeout.
    fn read(&mut self) -> Result<Option<Message>, ViewerError> {
        match self.socket.read() {
            Ok(message) => Ok(Some(message)),
            Err(tungstenite::Error::Io(e))
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                Ok(None)
            }
            Err(e) => Err(self.socket_error(e)),
        }
    }

    fn socket_error(&self, e: tungstenite::Error) -> ViewerError {
        ViewerError::Socket {
            url: self.url.clone(),
            source: Box::new(e),
        }
    }

    fn protocol(&self, detail: String) -> ViewerError {
        ViewerError::Protocol {
            url: self.url.clone(),
            detail,
        }
    }
}
