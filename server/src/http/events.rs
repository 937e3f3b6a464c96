//! `/api/v1/events`: object changes as server-sent events.

use super::*;

pub(super) fn sse_event(item: Result<Arc<ObjectEvent>, BroadcastStreamRecvError>) -> Option<Event> {
    let event = match item {
        Ok(e) => match e.as_ref() {
            ObjectEvent::Updated(json) => Ok(Event::default()
                .event("object")
                .data(String::from_utf8_lossy(json))),
            ObjectEvent::Removed(id) => Event::default()
                .event("removed")
                .json_data(RemovedEvent { id: id.clone() }),
        },
        Err(BroadcastStreamRecvError::Lagged(missed)) => Event::default()
            .event("lagged")
            .json_data(LaggedEvent { missed }),
    };
    match event {
        Ok(e) => Some(e),
        Err(err) => {
            tracing::warn!(%err, "cannot encode an object event");
            None
        }
    }
}

/// Object changes as server-sent events.
///
/// Event `object`: a created or updated object (`FusedObject` JSON). Event `removed`: an object
/// merged into another or deleted (`RemovedEvent`). Event `lagged`: the client read too slowly
/// and missed events (`LaggedEvent`); the stream continues. A comment is sent every 15 s to keep
/// the connection alive.
#[utoipa::path(
    get,
    path = "/api/v1/events",
    tag = "objects",
    responses((status = 200, description = "An endless `text/event-stream`", body = String,
        content_type = "text/event-stream"),
        (status = 503, description = "Too many event streams open (`[http].max_event_streams`)", body = ErrorBody))
)]
pub(super) async fn events(
    State(shared): State<Arc<Shared>>,
    stop: Option<Extension<ShutdownSignal>>,
    caps: Option<Extension<Caps>>,
) -> Result<Sse<impl Stream<Item = Result<Event, Infallible>>>, Response> {
    // Held by the stream while it is open (`[http].max_event_streams`).
    let permit = match caps {
        Some(Extension(caps)) => match caps.event_streams.try_acquire_owned() {
            Ok(p) => Some(p),
            Err(_) => {
                shared.metrics.http_refused("event_streams");
                return Err(busy("too many event streams open"));
            }
        },
        None => None,
    };
    let rx = shared.events.subscribe();
    let stop: Pin<Box<dyn Future<Output = ()> + Send>> = match stop {
        Some(Extension(ShutdownSignal(mut rx))) => Box::pin(async move {
            // An error means the server is gone: stop too.
            let _ = rx.wait_for(|stopping| *stopping).await;
        }),
        None => Box::pin(futures::future::pending()),
    };
    let stream = BroadcastStream::new(rx)
        .filter_map(move |item| {
            let _held = &permit;
            std::future::ready(sse_event(item).map(Ok))
        })
        .take_until(stop);
    Ok(Sse::new(stream).keep_alive(KeepAlive::new().interval(SSE_KEEP_ALIVE)))
}
