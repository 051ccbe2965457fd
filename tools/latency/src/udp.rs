//! UDP loopback sockets for the baseline: non-blocking, one message per datagram ([`wire`]).
//!
//! [`wire`]: crate::wire

use std::io;
use std::net::{Ipv4Addr, SocketAddrV4, UdpSocket};
use std::os::fd::AsRawFd;
use std::time::Duration;

use crate::wire::{self, Wire};

/// Receive buffer size (bytes): larger than any message, so a longer datagram is seen as one.
pub const RECV_BUFFER_BYTES: usize = 512;

/// A non-blocking UDP socket bound to `127.0.0.1:port` (`port` 0: the kernel picks one; read
/// it with `local_addr`).
///
/// # Errors
/// The OS error of `bind` or of making the socket non-blocking.
pub fn bind_loopback(port: u16) -> io::Result<UdpSocket> {
    let socket = UdpSocket::bind(SocketAddrV4::new(Ipv4Addr::LOCALHOST, port))?;
    socket.set_nonblocking(true)?;
    Ok(socket)
}

/// A non-blocking socket on an ephemeral loopback port, connected to `127.0.0.1:peer_port`:
/// `send` goes there.
///
/// # Errors
/// The OS error of `bind` or `connect`.
pub fn connect_loopback(peer_port: u16) -> io::Result<UdpSocket> {
    let socket = bind_loopback(0)?;
    socket.connect(SocketAddrV4::new(Ipv4Addr::LOCALHOST, peer_port))?;
    Ok(socket)
}

/// The port a socket is bound to.
///
/// # Errors
/// The OS error of `getsockname`.
pub fn port_of(socket: &UdpSocket) -> io::Result<u16> {
    Ok(socket.local_addr()?.port())
}

/// Sends `message` on a connected socket (one datagram).
///
/// # Errors
/// The OS error: `WouldBlock` when the send buffer is full, `ConnectionRefused` after the peer's
/// port was found closed.
///
/// # Real-time
/// Does not allocate or lock; one system call, never blocks (the socket is non-blocking).
#[inline]
pub fn send<T: Wire>(socket: &UdpSocket, message: &T) -> io::Result<()> {
    socket.send(wire::as_bytes(message)).map(|_| ())
}

/// What one non-blocking receive found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Recv<T> {
    /// A message.
    Message(T),
    /// A datagram that is not one message long (dropped).
    Malformed {
        /// Its length (bytes).
        len: usize,
    },
    /// Nothing queued.
    Empty,
}

/// Takes one datagram if one is queued.
///
/// # Errors
/// The OS error other than `WouldBlock` (which is [`Recv::Empty`]).
///
/// # Real-time
/// Does not allocate or lock; one system call, never blocks.
#[inline]
pub fn try_recv<T: Wire>(
    socket: &UdpSocket,
    buffer: &mut [u8; RECV_BUFFER_BYTES],
) -> io::Result<Recv<T>> {
    match socket.recv(buffer) {
        Ok(len) => Ok(match wire::from_bytes::<T>(&buffer[..len]) {
            Some(message) => Recv::Message(message),
            None => Recv::Malformed { len },
        }),
        Err(e) if e.kind() == io::ErrorKind::WouldBlock => Ok(Recv::Empty),
        Err(e) => Err(e),
    }
}

/// Sleeps until a datagram is queued, `timeout` passes or a signal arrives (`ppoll`, ns
/// resolution); returns whether the socket is readable.
///
/// # Errors
/// The OS error of `ppoll` other than `EINTR` (which returns `false`).
///
/// # Real-time
/// Blocks up to `timeout`; does not allocate or lock.
pub fn wait_readable(socket: &UdpSocket, timeout: Duration) -> io::Result<bool> {
    let mut fd = libc::pollfd {
        fd: socket.as_raw_fd(),
        events: libc::POLLIN,
        revents: 0,
    };
    let ts = libc::timespec {
        tv_sec: timeout.as_secs() as libc::time_t,
        tv_nsec: timeout.subsec_nanos() as libc::c_long,
    };
    // SAFETY: one valid pollfd, a valid timespec, no signal mask change (null).
    let n = unsafe { libc::ppoll(&mut fd, 1, &ts, core::ptr::null()) };
    if n >= 0 {
        return Ok(n > 0);
    }
    let error = io::Error::last_os_error();
    if error.kind() == io::ErrorKind::Interrupted {
        Ok(false)
    } else {
        Err(error)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tipguard_wire::ImuSample;

    #[test]
    fn a_message_crosses_the_loopback() {
        let receiver = bind_loopback(0).unwrap();
        let sender = connect_loopback(port_of(&receiver).unwrap()).unwrap();
        let mut buffer = [0u8; RECV_BUFFER_BYTES];
        assert_eq!(
            try_recv::<ImuSample>(&receiver, &mut buffer).unwrap(),
            Recv::Empty
        );
        let sample = ImuSample::new(5, 10, [1.0, 2.0, 3.0], [4.0, 5.0, 6.0]);
        send(&sender, &sample).unwrap();
        assert!(wait_readable(&receiver, Duration::from_secs(5)).unwrap());
        assert_eq!(
            try_recv::<ImuSample>(&receiver, &mut buffer).unwrap(),
            Recv::Message(sample)
        );
        sender.send(&[0u8; 3]).unwrap();
        assert!(wait_readable(&receiver, Duration::from_secs(5)).unwrap());
        assert_eq!(
            try_recv::<ImuSample>(&receiver, &mut buffer).unwrap(),
            Recv::Malformed { len: 3 }
        );
    }

    #[test]
    fn waiting_on_a_quiet_socket_times_out() {
        let receiver = bind_loopback(0).unwrap();
        assert!(!wait_readable(&receiver, Duration::from_millis(1)).unwrap());
    }
}
