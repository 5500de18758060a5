//! The Hokuyo URG-04LX over a serial port, speaking **SCIP 2.0**.
//!
//! Opening does the handshake: `SCIP2.0` (switches an SCIP 1.1 firmware to 2.0; any
//! status is accepted), `VV` (vendor, product, firmware, serial), `PP` (the geometry:
//! `DMIN`, `DMAX`, `ARES`, `AMIN`, `AMAX`, `AFRT`, `SCAN`), `II` (state, logged) and
//! `BM` (laser on; status `02` = already on is fine). Each [`Laser::scan`] sends one
//! `GD<first step><last step><cluster>;<tag>` and decodes the reply:
//!
//! ```text
//! GD0044072501;w00001     echo of the command (the tag tells stale replies apart)
//! 00P                     status (00 or 99 = ok) + checksum
//! ?]gn7                   timestamp, 4 characters (ms, 24 bits) + checksum
//! 0m20m30m4…              data lines: up to 64 characters + checksum
//! …
//!                         a blank line ends the reply
//! ```
//!
//! Every line's checksum is `(sum of its bytes) & 0x3F + 0x30` (for `KEY:value;c`
//! lines of `VV`/`PP`/`II`, the sum excludes the `;`). Ranges are 3 characters of 6
//! bits each (character − 0x30), big-endian, in millimetres; the data may wrap from
//! one line to the next. Values below 20 mm are error codes and read `NaN`; values
//! beyond `DMAX` read `INFINITY`.
//!
//! Robustness:
//! - **Resynchronising**: before each command the input is flushed; then every line is
//!   discarded until one that ends with the echoed command (garbage, stale or
//!   truncated replies).
//! - **Checksums**: a bad line makes the scan fail with [`LaserError::Checksum`] after
//!   the rest of that reply is drained, so the next scan starts clean.
//! - **Timeouts**: each read waits at most `read_timeout_ms`, a whole reply at most
//!   `reply_timeout_ms` ([`LaserError::Timeout`]).
//! - **Unplugging**: an I/O error that means the port is gone (hang-up, `EIO`,
//!   `ENXIO`, `ENODEV`) gives [`LaserError::Disconnected`]; further scans fail the same
//!   way until [`Laser::reconnect`] reopens the same path and redoes the handshake (or
//!   [`HokuyoLaser::reconnect_to`] opens another path — a USB adapter that comes back
//!   under a new name, or, in the tests, a new pseudo-terminal).

use crate::serial_port::is_disconnect;
use std::f64::consts::PI;
use std::io::{self, Read, Write};
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};
use serialport::{ClearBuffer, SerialPort};

use super::{Laser, LaserError, LaserInfo, LaserScan};

/// Settings of the Hokuyo driver.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HokuyoConfig {
    /// The serial port's path (default `/dev/ttyACM0`, the URG-04LX's USB port).
    pub port: String,
    /// Baud rate (default 115200; ignored over USB, 19200 is the RS-232 default).
    pub baud: u32,
    /// The longest a single read waits, milliseconds (default 100).
    pub read_timeout_ms: u64,
    /// The longest a whole reply may take, milliseconds (default 1000).
    pub reply_timeout_ms: u64,
    /// Neighbouring steps merged into one beam (`GD` cluster count, 1 … 99; default 1).
    pub cluster: u8,
}

impl Default for HokuyoConfig {
    fn default() -> Self {
        Self {
            port: "/dev/ttyACM0".to_owned(),
            baud: 115_200,
            read_timeout_ms: 100,
            reply_timeout_ms: 1000,
            cluster: 1,
        }
    }
}

/// The scanner's geometry as `PP` reports it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct HokuyoParams {
    /// Shortest range, mm (`DMIN`).
    pub dmin_mm: u32,
    /// Longest range, mm (`DMAX`).
    pub dmax_mm: u32,
    /// Steps per full turn (`ARES`).
    pub ares: u32,
    /// First measured step (`AMIN`).
    pub amin: u32,
    /// Last measured step (`AMAX`).
    pub amax: u32,
    /// The step that points forward (`AFRT`).
    pub afrt: u32,
    /// Motor speed, rpm (`SCAN`).
    pub scan_rpm: u32,
}

/// The SCIP 2.0 checksum character of `bytes`.
pub fn checksum(bytes: &[u8]) -> u8 {
    let sum: u32 = bytes.iter().map(|&b| u32::from(b)).sum();
    (sum & 0x3F) as u8 + 0x30
}

/// Decodes a SCIP 2/3/4-character value (each character − 0x30 gives 6 bits,
/// big-endian); `None` if a character is outside `0x30 ..= 0x6F` or there are more
/// than 5 characters.
pub fn decode(chars: &[u8]) -> Option<u32> {
    if chars.len() > 5 {
        return None;
    }
    chars.iter().try_fold(0u32, |acc, &c| {
        (0x30..=0x6F)
            .contains(&c)
            .then(|| (acc << 6) | u32::from(c - 0x30))
    })
}

/// Encodes `value` in `n` SCIP characters (the inverse of [`decode`]; the high bits
/// beyond `6 n` are dropped).
pub fn encode(value: u32, n: usize) -> Vec<u8> {
    (0..n)
        .rev()
        .map(|i| ((value >> (6 * i)) & 0x3F) as u8 + 0x30)
        .collect()
}

/// A Hokuyo URG-04LX (or another SCIP 2.0 scanner) on a serial port.
pub struct HokuyoLaser {
    config: HokuyoConfig,
    port: Option<Box<dyn SerialPort>>,
    buf: Vec<u8>,
    info: LaserInfo,
    params: HokuyoParams,
    epoch: Instant,
    seq: u32,
    last_device_stamp_ms: Option<u32>,
}

impl std::fmt::Debug for HokuyoLaser {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("HokuyoLaser")
            .field("config", &self.config)
            .field("connected", &self.port.is_some())
            .field("info", &self.info)
            .field("params", &self.params)
            .finish_non_exhaustive()
    }
}

/// A reply: the status and the payload lines (checksums verified, still attached).
struct Reply {
    status: String,
    lines: Vec<Vec<u8>>,
    received: Instant,
}

impl HokuyoLaser {
    /// Opens `config.port` and does the handshake (`SCIP2.0`, `VV`, `PP`, `II`, `BM`).
    pub fn open(config: HokuyoConfig) -> Result<Self, LaserError> {
        if config.baud == 0 || !(1..=99).contains(&config.cluster) {
            return Err(LaserError::InvalidConfig {
                reason: format!(
                    "baud must be > 0 and cluster 1 … 99 (got baud {}, cluster {})",
                    config.baud, config.cluster
                ),
            });
        }
        if config.read_timeout_ms == 0 || config.reply_timeout_ms == 0 {
            return Err(LaserError::InvalidConfig {
                reason: "read_timeout_ms and reply_timeout_ms must be > 0".to_owned(),
            });
        }
        let mut laser = Self {
            config,
            port: None,
            buf: Vec::new(),
            info: LaserInfo::urg_04lx(),
            params: HokuyoParams {
                dmin_mm: 20,
                dmax_mm: 5600,
                ares: 1024,
                amin: 44,
                amax: 725,
                afrt: 384,
                scan_rpm: 600,
            },
            epoch: Instant::now(),
            seq: 0,
            last_device_stamp_ms: None,
        };
        laser.connect()?;
        Ok(laser)
    }

    /// The settings in use.
    pub fn config(&self) -> &HokuyoConfig {
        &self.config
    }

    /// The geometry the scanner reported (`PP`).
    pub fn params(&self) -> &HokuyoParams {
        &self.params
    }

    /// The device's own timestamp of the newest scan, milliseconds (24 bits, wraps
    /// every 4.66 h), if a scan has been read.
    pub fn last_device_stamp_ms(&self) -> Option<u32> {
        self.last_device_stamp_ms
    }

    /// True while the port is open (false after [`LaserError::Disconnected`]).
    pub fn is_connected(&self) -> bool {
        self.port.is_some()
    }

    /// Switches to another port path and reconnects there (a USB adapter that came
    /// back under a new name). On failure the new path is kept for the next
    /// [`Laser::reconnect`].
    pub fn reconnect_to(&mut self, port: impl Into<String>) -> Result<(), LaserError> {
        self.config.port = port.into();
        self.reconnect()
    }

    /// Opens the port and does the handshake.
    fn connect(&mut self) -> Result<(), LaserError> {
        self.port = None;
        self.buf.clear();
        let port = serialport::new(&self.config.port, self.config.baud)
            .timeout(Duration::from_millis(self.config.read_timeout_ms))
            .open()
            .map_err(|source| LaserError::Open {
                port: self.config.port.clone(),
                source,
            })?;
        self.port = Some(port);
        let result = self.handshake();
        if let Err(LaserError::Disconnected { .. }) = &result {
            self.port = None;
        }
        result
    }

    fn handshake(&mut self) -> Result<(), LaserError> {
        // Any status: "0" from SCIP 1.1 firmware, "0E" when already in SCIP 2.0.
        self.command("SCIP2.0", None)?;
        let vv = self.command("VV", Some(&["00"]))?;
        let vv = key_values("VV", &vv.lines)?;
        let pp = self.command("PP", Some(&["00"]))?;
        let pp = key_values("PP", &pp.lines)?;
        let num = |key: &str| -> Result<u32, LaserError> {
            let v = lookup(&pp, key).ok_or_else(|| LaserError::Protocol {
                command: "PP".to_owned(),
                reason: format!("no {key}"),
            })?;
            v.trim().parse().map_err(|_| LaserError::Protocol {
                command: "PP".to_owned(),
                reason: format!("{key} is not a number: {v:?}"),
            })
        };
        let params = HokuyoParams {
            dmin_mm: num("DMIN")?,
            dmax_mm: num("DMAX")?,
            ares: num("ARES")?,
            amin: num("AMIN")?,
            amax: num("AMAX")?,
            afrt: num("AFRT")?,
            scan_rpm: num("SCAN")?,
        };
        if params.ares == 0
            || params.amin > params.amax
            || params.amax > 9999
            || params.dmin_mm >= params.dmax_mm
        {
            return Err(LaserError::Protocol {
                command: "PP".to_owned(),
                reason: format!("inconsistent parameters {params:?}"),
            });
        }
        let ii = self.command("II", Some(&["00"]))?;
        tracing::debug!(
            state = ?key_values("II", &ii.lines).unwrap_or_default(),
            port = %self.config.port,
            "laser state"
        );
        self.command("BM", Some(&["00", "02"]))?;

        let text = |key: &str| lookup(&vv, key).unwrap_or_default().to_owned();
        let step = 2.0 * PI / f64::from(params.ares);
        let cluster = u32::from(self.config.cluster);
        let steps = params.amax - params.amin + 1;
        self.info = LaserInfo {
            vendor: text("VEND"),
            model: text("PROD"),
            firmware: text("FIRM"),
            serial: text("SERI"),
            range_min_m: params.dmin_mm as f32 / 1000.0,
            range_max_m: params.dmax_mm as f32 / 1000.0,
            angle_min_rad: (f64::from(params.amin) + f64::from(cluster - 1) / 2.0
                - f64::from(params.afrt))
                * step,
            angle_increment_rad: f64::from(cluster) * step,
            beam_count: steps.div_ceil(cluster) as usize,
            scan_rate_hz: f64::from(params.scan_rpm) / 60.0,
        };
        self.params = params;
        tracing::info!(
            model = %self.info.model,
            firmware = %self.info.firmware,
            serial = %self.info.serial,
            port = %self.config.port,
            "laser connected"
        );
        Ok(())
    }

    /// Sends `cmd` and reads its reply. `ok` lists the accepted statuses (`None`:
    /// any). Lines before the echo are discarded; payload checksums are verified.
    fn command(&mut self, cmd: &str, ok: Option<&[&str]>) -> Result<Reply, LaserError> {
        let deadline = Instant::now() + Duration::from_millis(self.config.reply_timeout_ms);
        let port_name = self.config.port.clone();
        {
            let port = self.port_mut()?;
            if let Err(e) = port.clear(ClearBuffer::Input) {
                tracing::debug!(error = %e, port = %port_name, "could not flush the input");
            }
            // No `flush`: a tty write reaches the kernel at once, and serialport's flush
            // (`tcdrain`) hides the errno that tells a vanished port from other errors.
            let written = port.write_all(format!("{cmd}\n").as_bytes());
            if let Err(e) = written {
                return Err(self.io_error(e));
            }
        }
        self.buf.clear();

        // Resynchronise: skip everything up to the echo.
        let mut skipped = 0usize;
        loop {
            let line = self.read_line(deadline, cmd)?;
            if line.ends_with(cmd.as_bytes()) {
                break;
            }
            skipped += 1;
        }
        if skipped > 0 {
            tracing::debug!(skipped, command = cmd, "discarded lines before the echo");
        }

        // A line that ends with the echo again means the reply so far was cut off and
        // a new one starts: begin again from its status line.
        let (status, lines, received, bad) = 'reply: loop {
            let status_line = self.read_line(deadline, cmd)?;
            let received = Instant::now();
            let mut bad: Option<Vec<u8>> = None;
            let status = match status_line.as_slice() {
                [a, b, sum] => {
                    if checksum(&[*a, *b]) != *sum {
                        bad = Some(status_line.clone());
                    }
                    String::from_utf8_lossy(&[*a, *b]).into_owned()
                }
                other => String::from_utf8_lossy(other).into_owned(),
            };
            let mut lines = Vec::new();
            loop {
                let line = match self.read_line(deadline, cmd) {
                    Ok(l) => l,
                    // A corrupt reply is reported as such even if its end never came.
                    Err(LaserError::Timeout { .. }) if bad.is_some() => break,
                    Err(e) => return Err(e),
                };
                if line.is_empty() {
                    break;
                }
                if line.ends_with(cmd.as_bytes()) {
                    tracing::debug!(command = cmd, "reply cut off; resynchronised");
                    continue 'reply;
                }
                if bad.is_none() && !line_checksum_ok(&line) {
                    bad = Some(line.clone());
                }
                lines.push(line);
            }
            break (status, lines, received, bad);
        };
        if let Some(line) = bad {
            return Err(LaserError::Checksum {
                command: cmd.to_owned(),
                line: String::from_utf8_lossy(&line).into_owned(),
            });
        }
        if let Some(ok) = ok
            && !ok.contains(&status.as_str())
        {
            return Err(LaserError::Status {
                command: cmd.to_owned(),
                status,
            });
        }
        Ok(Reply {
            status,
            lines,
            received,
        })
    }

    fn port_mut(&mut self) -> Result<&mut Box<dyn SerialPort>, LaserError> {
        let name = self.config.port.clone();
        self.port.as_mut().ok_or_else(|| LaserError::Disconnected {
            port: name,
            source: io::Error::new(
                io::ErrorKind::NotConnected,
                "the port is closed; reconnect first",
            ),
        })
    }

    /// Classifies an I/O error; a vanished port closes it.
    fn io_error(&mut self, source: io::Error) -> LaserError {
        let port = self.config.port.clone();
        if is_disconnect(&source) {
            tracing::debug!(error = %source, port = %port, "laser port vanished");
            self.port = None;
            LaserError::Disconnected { port, source }
        } else {
            LaserError::Io { port, source }
        }
    }

    /// One line without its `\n` (and `\r`), waiting until `deadline`.
    fn read_line(&mut self, deadline: Instant, what: &str) -> Result<Vec<u8>, LaserError> {
        let read_timeout = Duration::from_millis(self.config.read_timeout_ms);
        let started = Instant::now();
        loop {
            if let Some(pos) = self.buf.iter().position(|&b| b == b'\n') {
                let mut line: Vec<u8> = self.buf.drain(..=pos).collect();
                line.pop();
                if line.last() == Some(&b'\r') {
                    line.pop();
                }
                return Ok(line);
            }
            let now = Instant::now();
            if now >= deadline {
                return Err(LaserError::Timeout {
                    what: what.to_owned(),
                    waited_ms: now.duration_since(started).as_millis() as u64,
                });
            }
            let wait = read_timeout
                .min(deadline - now)
                .max(Duration::from_millis(1));
            let mut chunk = [0u8; 1024];
            let port = self.port_mut()?;
            let got = port
                .set_timeout(wait)
                .map_err(io::Error::from)
                .and_then(|()| port.read(&mut chunk));
            match got {
                Ok(0) => {
                    return Err(self.io_error(io::Error::new(
                        io::ErrorKind::UnexpectedEof,
                        "end of file on the serial port",
                    )));
                }
                Ok(n) => self.buf.extend_from_slice(&chunk[..n]),
                Err(e)
                    if matches!(
                        e.kind(),
                        io::ErrorKind::TimedOut
                            | io::ErrorKind::WouldBlock
                            | io::ErrorKind::Interrupted
                    ) => {}
                Err(e) => return Err(self.io_error(e)),
            }
        }
    }
}

/// True when the last byte of `line` is the checksum of the rest (or, for
/// `KEY:value;c` lines, of the rest without the `;`).
fn line_checksum_ok(line: &[u8]) -> bool {
    let Some((&sum, body)) = line.split_last() else {
        return false;
    };
    checksum(body) == sum
        || body
            .split_last()
            .is_some_and(|(&semi, kv)| semi == b';' && checksum(kv) == sum)
}

/// The `KEY:value;c` lines of a `VV`/`PP`/`II` reply.
fn key_values(command: &str, lines: &[Vec<u8>]) -> Result<Vec<(String, String)>, LaserError> {
    lines
        .iter()
        .map(|line| {
            let text = String::from_utf8_lossy(line);
            let body = text.get(..text.len().saturating_sub(2)).unwrap_or_default();
            body.split_once(':')
                .map(|(k, v)| (k.to_owned(), v.to_owned()))
                .ok_or_else(|| LaserError::Protocol {
                    command: command.to_owned(),
                    reason: format!("not a KEY:value line: {text:?}"),
                })
        })
        .collect()
}

fn lookup<'a>(kv: &'a [(String, String)], key: &str) -> Option<&'a str> {
    kv.iter().find(|(k, _)| k == key).map(|(_, v)| v.as_str())
}

impl Laser for HokuyoLaser {
    fn name(&self) -> &str {
        "hokuyo"
    }

    fn scan(&mut self) -> Result<LaserScan, LaserError> {
        self.seq = (self.seq + 1) % 100_000;
        let cmd = format!(
            "GD{:04}{:04}{:02};w{:05}",
            self.params.amin, self.params.amax, self.config.cluster, self.seq
        );
        let reply = self.command(&cmd, Some(&["00", "99"]))?;
        let protocol = |reason: String| LaserError::Protocol {
            command: cmd.clone(),
            reason,
        };
        let Some((stamp_line, data_lines)) = reply.lines.split_first() else {
            return Err(protocol(format!("no timestamp (status {})", reply.status)));
        };
        let stamp = stamp_line
            .get(..4)
            .filter(|_| stamp_line.len() == 5)
            .and_then(decode)
            .ok_or_else(|| protocol(format!("bad timestamp line {stamp_line:?}")))?;
        let mut data = Vec::with_capacity(self.info.beam_count * 3);
        for line in data_lines {
            if line.len() > 65 {
                return Err(protocol(format!("data line of {} characters", line.len())));
            }
            data.extend_from_slice(&line[..line.len() - 1]);
        }
        let expected = self.info.beam_count * 3;
        if data.len() != expected {
            return Err(protocol(format!(
                "truncated data: {} of {expected} characters",
                data.len()
            )));
        }
        let dmax = self.params.dmax_mm;
        let ranges_m = data
            .chunks_exact(3)
            .map(|c| {
                decode(c).map(|mm| {
                    if mm < 20 {
                        f32::NAN
                    } else if mm > dmax {
                        f32::INFINITY
                    } else {
                        mm as f32 / 1000.0
                    }
                })
            })
            .collect::<Option<Vec<f32>>>()
            .ok_or_else(|| protocol("a range character out of 0x30 … 0x6F".to_owned()))?;
        self.last_device_stamp_ms = Some(stamp);
        Ok(LaserScan {
            stamp_s: reply.received.duration_since(self.epoch).as_secs_f64(),
            angle_min_rad: self.info.angle_min_rad,
            angle_increment_rad: self.info.angle_increment_rad,
            ranges_m,
            range_min_m: self.info.range_min_m,
            range_max_m: self.info.range_max_m,
        })
    }

    fn info(&self) -> &LaserInfo {
        &self.info
    }

    fn reconnect(&mut self) -> Result<(), LaserError> {
        tracing::info!(port = %self.config.port, "reconnecting the laser");
        self.connect()
    }
}

#[cfg(test)]
mod tests;
