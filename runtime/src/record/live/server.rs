//! The live view's server: a WebSocket listener on a thread of its own, with its own
//! single-threaded tokio runtime, one task per client.
//!
//! Guarantees:
//! - the address is bound before [`LiveServer::bind`] returns, so an address in use (or not of
//!   this machine) is a [`LiveError`] at once, and a client may connect from then on;
//! - a client that does not offer the subprotocol `foxglove.websocket.v1` is refused at the
//!   handshake (HTTP 400); one that does gets `serverInfo` and `advertise`, then the messages of
//!   the channels it subscribes to, in the order the recorder received them, less those its
//!   queue dropped while it was slow;
//! - no network I/O happens on the recorder's thread: it only calls [`Hub::publish`] through
//!   the [`LiveFeed`];
//! - [`LiveServer::stop`] closes the listener and every connection and returns the counts
//!   (what was still queued for a client then is counted as queued, never sent).

use std::net::SocketAddr;
use std::sync::Arc;

use futures_util::{SinkExt, StreamExt};
use tokio::net::{TcpListener, TcpStream};
use tokio_tungstenite::WebSocketStream;
use tokio_tungstenite::tungstenite::handshake::server::{ErrorResponse, Request, Response};
use tokio_tungstenite::tungstenite::http::{HeaderValue, StatusCode};
use tokio_tungstenite::tungstenite::{Error as WsError, Message};

use super::hub::{CLIENT_BUDGET, Client, Hub, LiveStats};
use super::protocol::{self, ClientMessage, Level, SUBPROTOCOL};
use crate::record::output::Output;
use crate::record::sink::SinkError;
use crate::record::topics::Topic;

/// Why the live view cannot start.
#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    /// The address cannot be listened on.
    #[error("live view: cannot listen on {addr}: {source}")]
    Bind {
        /// The address.
        addr: SocketAddr,
        /// The cause (in use, not this machine's, ...).
        #[source]
        source: std::io::Error,
    },
    /// Its thread or runtime could not start.
    #[error("live view: starting its thread: {0}")]
    Start(#[source] std::io::Error),
}

/// The recorder's side of the live view: an [`Output`] that queues for the subscribed clients.
#[derive(Clone, Debug)]
pub struct LiveFeed(Arc<Hub>);

impl Output for LiveFeed {
    fn wants(&self, topic: Topic) -> bool {
        self.0.wants(topic)
    }

    fn write(
        &mut self,
        topic: Topic,
        log_ns: u64,
        _publish_ns: u64,
        message: &[u8],
    ) -> Result<(), SinkError> {
        self.0.publish(topic, log_ns, message);
        Ok(())
    }

    fn end_of_step(&mut self) -> Result<(), SinkError> {
        Ok(())
    }
}

/// A running live view.
pub struct LiveServer {
    addr: SocketAddr,
    hub: Arc<Hub>,
    stop: tokio::sync::oneshot::Sender<()>,
    thread: std::thread::JoinHandle<()>,
}

impl LiveServer {
    /// Listens on `addr` and serves the Foxglove WebSocket protocol there.
    pub fn bind(addr: SocketAddr) -> Result<Self, LiveError> {
        let bind = |source| LiveError::Bind { addr, source };
        let listener = std::net::TcpListener::bind(addr).map_err(bind)?;
        listener.set_nonblocking(true).map_err(bind)?;
        let addr = listener.local_addr().map_err(bind)?;
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_io()
            .build()
            .map_err(LiveError::Start)?;
        let hub = Arc::new(Hub::new(CLIENT_BUDGET));
        let (stop, stopped) = tokio::sync::oneshot::channel();
        let served = Arc::clone(&hub);
        let thread = std::thread::Builder::new()
            .name("live".into())
            .spawn(move || {
                runtime.block_on(async move {
                    match TcpListener::from_std(listener) {
                        Ok(listener) => tokio::select! {
                            () = accept(listener, served) => {}
                            _ = stopped => {}
                        },
                        Err(error) => tracing::error!(%error, "the live view cannot listen"),
                    }
                });
                // Dropping the runtime ends every client's task and closes its connection.
            })
            .map_err(LiveError::Start)?;
        tracing::info!(
            "live view on ws://{addr} (Foxglove: Open connection, Foxglove WebSocket, ws://{addr})"
        );
        Ok(Self {
            addr,
            hub,
            stop,
            thread,
        })
    }

    /// The address it listens on.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// What the recorder feeds.
    pub fn feed(&self) -> LiveFeed {
        LiveFeed(Arc::clone(&self.hub))
    }

    /// Closes the listener and every connection; returns what it did.
    pub fn stop(self) -> LiveStats {
        let _ = self.stop.send(());
        if self.thread.join().is_err() {
            tracing::error!("the live view's thread panicked");
        }
        self.hub.stats()
    }
}

async fn accept(listener: TcpListener, hub: Arc<Hub>) {
    let session = format!("{}", crate::record::recorder::wall_ns());
    let hello = Arc::new([protocol::server_info(&session), protocol::advertise()]);
    loop {
        match listener.accept().await {
            Ok((stream, peer)) => {
                tokio::spawn(serve(stream, peer, Arc::clone(&hub), Arc::clone(&hello)));
            }
            Err(error) => tracing::warn!(%error, "the live view could not accept a connection"),
        }
    }
}

/// Takes the handshake of a client offering [`SUBPROTOCOL`], and refuses any other.
fn negotiate(request: &Request, mut response: Response) -> Result<Response, ErrorResponse> {
    let offered = request
        .headers()
        .get_all("Sec-WebSocket-Protocol")
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(','))
        .any(|p| p.trim() == SUBPROTOCOL);
    if offered {
        response.headers_mut().insert(
            "Sec-WebSocket-Protocol",
            HeaderValue::from_static(SUBPROTOCOL),
        );
        Ok(response)
    } else {
        let mut refusal = ErrorResponse::new(Some(format!(
            "robrl's live view speaks only the subprotocol {SUBPROTOCOL}\n"
        )));
        *refusal.status_mut() = StatusCode::BAD_REQUEST;
        Err(refusal)
    }
}

async fn serve(stream: TcpStream, peer: SocketAddr, hub: Arc<Hub>, hello: Arc<[String; 2]>) {
    let ws = match tokio_tungstenite::accept_hdr_async(stream, negotiate).await {
        Ok(ws) => ws,
        Err(error) => {
            tracing::info!(%peer, %error, "live view: refused a connection");
            return;
        }
    };
    let client = hub.join();
    tracing::info!(%peer, "live view: a client connected");
    let ended = talk(ws, &hub, &client, &hello).await;
    hub.leave(&client);
    let (sent, dropped) = (client.sent(), client.dropped());
    match ended {
        Ok(()) => tracing::info!(%peer, sent, dropped, "live view: a client left"),
        Err(error) => tracing::info!(%peer, sent, dropped, %error, "live view: a client was lost"),
    }
}

async fn talk(
    mut ws: WebSocketStream<TcpStream>,
    hub: &Hub,
    client: &Client,
    hello: &[String; 2],
) -> Result<(), WsError> {
    for text in hello {
        ws.send(Message::text(text.as_str())).await?;
    }
    loop {
        tokio::select! {
            incoming = ws.next() => match incoming {
                None | Some(Ok(Message::Close(_))) => return Ok(()),
                Some(Err(error)) => return Err(error),
                Some(Ok(Message::Text(text))) => {
                    if let Some(reply) = take(hub, client, text.as_str()) {
                        ws.send(Message::text(reply)).await?;
                    }
                }
                Some(Ok(_)) => {}
            },
            () = client.wake.notified() => {
                for m in client.take() {
                    let frame = protocol::message_data(m.subscription, m.log_ns, &m.payload);
                    ws.feed(Message::binary(frame)).await?;
                }
                ws.flush().await?;
            }
        }
    }
}

/// Takes a client's text message; the `status` to send back, if any.
fn take(hub: &Hub, client: &Client, text: &str) -> Option<String> {
    match protocol::parse(text) {
        Ok(ClientMessage::Subscribe { subscriptions }) => {
            let unknown: Vec<u64> = subscriptions
                .iter()
                .filter_map(|s| match Topic::of_channel_id(s.channel_id) {
                    Some(topic) => {
                        hub.subscribe(client, s.id, topic);
                        None
                    }
                    None => Some(s.channel_id),
                })
                .collect();
            (!unknown.is_empty())
                .then(|| protocol::status(Level::Error, &format!("no channels {unknown:?}")))
        }
        Ok(ClientMessage::Unsubscribe { subscription_ids }) => {
            for id in subscription_ids {
                hub.unsubscribe(client, id);
            }
            None
        }
        Err(error) => Some(protocol::status(Level::Warning, &error.to_string())),
    }
}

#[cfg(test)]
mod tests {
    use std::net::TcpStream;

    use tokio_tungstenite::tungstenite::client::IntoClientRequest;
    use tokio_tungstenite::tungstenite::{self, WebSocket};

    use super::*;
    use crate::wire::Stream;

    const DEPTH: Topic = Topic::Stream(Stream::DepthFrame);

    fn loopback() -> SocketAddr {
        SocketAddr::from(([127, 0, 0, 1], 0))
    }

    fn client(addr: SocketAddr, subprotocol: Option<&str>) -> Result<WebSocket<TcpStream>, String> {
        let stream = TcpStream::connect(addr).unwrap();
        stream
            .set_read_timeout(Some(std::time::Duration::from_secs(60)))
            .unwrap();
        let mut request = format!("ws://{addr}").into_client_request().unwrap();
        if let Some(p) = subprotocol {
            request
                .headers_mut()
                .insert("Sec-WebSocket-Protocol", p.parse().unwrap());
        }
        tungstenite::client(request, stream)
            .map(|(ws, _)| ws)
            .map_err(|e| e.to_string())
    }

    fn op(ws: &mut WebSocket<TcpStream>) -> serde_json::Value {
        let text = ws.read().unwrap().into_text().unwrap();
        serde_json::from_str(text.as_str()).unwrap()
    }

    #[test]
    fn a_subscriber_gets_what_the_feed_publishes_and_an_address_in_use_is_an_error() {
        let server = LiveServer::bind(loopback()).unwrap();
        let addr = server.addr();
        assert!(matches!(
            LiveServer::bind(addr),
            Err(LiveError::Bind { .. })
        ));
        let mut ws = client(addr, Some(SUBPROTOCOL)).unwrap();
        assert_eq!(op(&mut ws)["op"], "serverInfo");
        assert_eq!(op(&mut ws)["op"], "advertise");
        let subscribe = format!(
            r#"{{"op":"subscribe","subscriptions":[{{"id":4,"channelId":{}}},{{"id":5,"channelId":999}}]}}"#,
            DEPTH.channel_id()
        );
        ws.send(Message::text(subscribe)).unwrap();
        let status = op(&mut ws);
        assert_eq!(
            (status["op"].as_str(), status["level"].as_u64()),
            (Some("status"), Some(2))
        );
        // The status follows the subscription, so the hub has it.
        let mut feed = server.feed();
        assert!(feed.wants(DEPTH));
        assert!(!feed.wants(Topic::Timing));
        feed.write(DEPTH, 42, 41, br#"{"x":1}"#).unwrap();
        let frame = ws.read().unwrap().into_data();
        assert_eq!(
            &frame[..],
            &protocol::message_data(4, 42, br#"{"x":1}"#)[..]
        );
        drop(ws);
        let stats = server.stop();
        assert_eq!(
            (stats.clients, stats.sent, stats.dropped, stats.queued),
            (1, 1, 0, 0)
        );
    }

    #[test]
    fn a_client_without_the_subprotocol_is_refused() {
        let server = LiveServer::bind(loopback()).unwrap();
        let refused = client(server.addr(), None).unwrap_err();
        assert!(refused.contains("400"), "{refused}");
        assert!(client(server.addr(), Some("json")).is_err());
        assert_eq!(server.stop().clients, 0);
    }
}
