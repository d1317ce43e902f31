//! The services of a run open to other programs (`crawler run --open`, docs/interface.md
//! "The open interface"), on the coordinator's side:
//!
//! - the state stream `crawler/<run>/state/0`: publish-subscribe of `[f64]` (one trajectory
//!   row per message) with the user header [`StateHeader`]; safe overflow, so a reader
//!   that falls behind loses its oldest rows and never slows the run;
//! - the input service `crawler/<run>/input/0`: publish-subscribe of [`ExternalInput`],
//!   published by other programs and read by the coordinator alone; safe overflow too (a
//!   program that floods it loses its oldest inputs, and never blocks).
//!
//! Other programs join the run's iceoryx2 domain with the config of
//! [`housekeeping::config`](super::housekeeping::config): the built-in defaults with the
//! file prefix `crawler.<run>.`. They give the types the names [`STATE_HEADER_TYPE`] and
//! [`EXTERNAL_INPUT_TYPE`] (and `f64` for the row's elements), and open the services (the
//! coordinator creates them before the segments start and removes them at the end).

use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::{ipc, AllocationStrategy, Node, ServiceName};

use super::error::{LinkCreateError, LinkError};
use super::names::{self, Kind, RunId};
use super::wire::{ExternalInput, StateHeader, COORDINATOR};

pub use super::wire::{EXTERNAL_INPUT_TYPE, STATE_HEADER_TYPE};

/// The most programs that may read the state stream at once.
pub const MAX_READERS: usize = 8;
/// The most programs that may publish inputs at once.
pub const MAX_WRITERS: usize = 8;
/// Rows a reader of the state stream can hold unread before it loses the oldest.
pub const STATE_BUFFER: usize = 1024;
/// The newest rows a reader that joins late is handed first.
pub const STATE_HISTORY: usize = 16;
/// Inputs the coordinator can hold unread (it reads them every pass of its collect loop).
pub const INPUT_BUFFER: usize = 256;

/// The coordinator's end of the open services.
pub struct OpenPorts {
    state_name: ServiceName,
    state: Publisher<ipc::Service, [f64], StateHeader>,
    input_name: ServiceName,
    input: Subscriber<ipc::Service, ExternalInput, ()>,
}

impl OpenPorts {
    /// Create both services of `run` on the coordinator's `node`, for rows of
    /// `row_len` numbers.
    pub fn create(
        node: &Node<ipc::Service>,
        run: &RunId,
        row_len: usize,
    ) -> Result<Self, LinkCreateError> {
        let me = COORDINATOR;
        let state_name = names::service(run, Kind::State, COORDINATOR);
        let service = |source| LinkCreateError::DataService {
            segment: me,
            service: state_name.to_string(),
            source,
        };
        let state = node
            .service_builder(&state_name)
            .publish_subscribe::<[f64]>()
            .user_header::<StateHeader>()
            .max_publishers(1)
            .max_subscribers(MAX_READERS)
            .max_nodes(MAX_READERS + 2)
            .subscriber_max_buffer_size(STATE_BUFFER)
            .history_size(STATE_HISTORY)
            .enable_safe_overflow(true)
            .open_or_create()
            .map_err(service)?;
        let state = state
            .publisher_builder()
            .initial_max_slice_len(row_len)
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .max_loaned_samples(1)
            .create()
            .map_err(|source| LinkCreateError::Publisher {
                segment: me,
                service: state_name.to_string(),
                source,
            })?;
        let input_name = names::service(run, Kind::Input, COORDINATOR);
        let input = node
            .service_builder(&input_name)
            .publish_subscribe::<ExternalInput>()
            .max_publishers(MAX_WRITERS)
            .max_subscribers(1)
            .max_nodes(MAX_WRITERS + 2)
            .subscriber_max_buffer_size(INPUT_BUFFER)
            .history_size(0)
            .enable_safe_overflow(true)
            .open_or_create()
            .map_err(|source| LinkCreateError::DataService {
                segment: me,
                service: input_name.to_string(),
                source,
            })?;
        let input = input
            .subscriber_builder()
            .buffer_size(INPUT_BUFFER)
            .create()
            .map_err(|source| LinkCreateError::Subscriber {
                segment: me,
                service: input_name.to_string(),
                source,
            })?;
        Ok(OpenPorts {
            state_name,
            state,
            input_name,
            input,
        })
    }

    /// Publish one row of the state stream.
    pub fn publish(&self, header: &StateHeader, row: &[f64]) -> Result<(), LinkError> {
        let send = |source| LinkError::Send {
            segment: COORDINATOR,
            service: self.state_name.to_string(),
            step: header.row,
            source,
        };
        let mut sample = self
            .state
            .loan_slice_uninit(row.len())
            .map_err(|e| send(e.into()))?;
        *sample.user_header_mut() = *header;
        sample.write_from_slice(row).send().map_err(send)?;
        Ok(())
    }

    /// Every input that has arrived, in arrival order.
    pub fn inputs(&self, sink: &mut dyn FnMut(ExternalInput)) -> Result<usize, LinkError> {
        let mut n = 0;
        loop {
            match self.input.receive() {
                Ok(Some(sample)) => {
                    sink(*sample.payload());
                    n += 1;
                }
                Ok(None) => return Ok(n),
                Err(source) => {
                    return Err(LinkError::Receive {
                        segment: COORDINATOR,
                        service: self.input_name.to_string(),
                        source,
                    })
                }
            }
        }
    }
}
