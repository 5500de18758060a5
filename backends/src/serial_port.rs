//! What the serial backends (turret, laser, base) share about their ports.

use std::io;

/// True for I/O errors that mean the port is gone (unplugged, the device reset, the
/// pseudo-terminal's other side closed), as opposed to a passing error.
pub(crate) fn is_disconnect(e: &io::Error) -> bool {
    const EIO: i32 = 5;
    const ENXIO: i32 = 6;
    const ENODEV: i32 = 19;
    matches!(
        e.kind(),
        io::ErrorKind::BrokenPipe
            | io::ErrorKind::UnexpectedEof
            | io::ErrorKind::NotConnected
            | io::ErrorKind::ConnectionReset
            | io::ErrorKind::ConnectionAborted
    ) || matches!(e.raw_os_error(), Some(EIO | ENXIO | ENODEV))
}
