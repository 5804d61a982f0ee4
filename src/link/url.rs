//! Connection addresses: `udpin:HOST:PORT`, `udpout:HOST:PORT`, `tcpout:HOST:PORT` and
//! `serial:DEVICE:BAUD` (MAVSDK's `udpin://HOST:PORT` and `serial:///dev/ttyUSB0:57600`
//! spellings are accepted too).

use std::fmt;

/// How to reach the vehicle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Listen on HOST:PORT and answer whoever sends to us (the vehicle or a router pushes to us).
    UdpIn,
    /// Send to HOST:PORT (the vehicle listens there, e.g. MAVSDK `udpin`, PX4 SITL 18570).
    UdpOut,
    /// Connect over TCP (ArduPilot SITL's 5760).
    TcpOut,
    /// A serial device (a telemetry radio, a USB autopilot) at this baud rate, 8N1, no flow
    /// control. `host` is the device path and `port` is 0.
    Serial {
        /// Bits per second.
        baud: u32,
    },
}

/// A parsed connection address.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LinkUrl {
    /// Transport and direction.
    pub mode: Mode,
    /// Host name or IP.
    pub host: String,
    /// Port.
    pub port: u16,
}

/// Why an address was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("bad connection address {url:?}: {reason} (expected udpin:HOST:PORT, udpout:HOST:PORT, tcpout:HOST:PORT or serial:DEVICE:BAUD)")]
pub struct UrlError {
    /// The address as given.
    pub url: String,
    /// What is wrong.
    pub reason: String,
}

impl LinkUrl {
    /// Parse `scheme:HOST:PORT` or `scheme://HOST:PORT`, or `serial:DEVICE:BAUD`.
    pub fn parse(s: &str) -> Result<LinkUrl, UrlError> {
        let err = |reason: &str| UrlError {
            url: s.to_string(),
            reason: reason.to_string(),
        };
        let (scheme, rest) = s.split_once(':').ok_or_else(|| err("no scheme"))?;
        let rest = rest.strip_prefix("//").unwrap_or(rest);
        let mode = match scheme {
            "udpin" => Mode::UdpIn,
            "udpout" | "udp" => Mode::UdpOut,
            "tcpout" | "tcp" => Mode::TcpOut,
            "serial" => return Self::parse_serial(rest).map_err(|r| err(&r)),
            _ => return Err(err("unknown scheme")),
        };
        let (host, port) = rest.rsplit_once(':').ok_or_else(|| err("no port"))?;
        let host = host.trim_start_matches('[').trim_end_matches(']');
        if host.is_empty() {
            return Err(err("no host"));
        }
        let port: u16 = port
            .parse()
            .map_err(|_| err("port is not a number 0..65535"))?;
        if port == 0 && mode != Mode::UdpIn {
            return Err(err("port 0 is only meaningful for udpin"));
        }
        Ok(LinkUrl {
            mode,
            host: host.to_string(),
            port,
        })
    }

    /// `DEVICE:BAUD` (after `serial:` and an optional `//`).
    fn parse_serial(rest: &str) -> Result<LinkUrl, String> {
        let (device, baud) = rest
            .rsplit_once(':')
            .ok_or("no baud rate (serial:DEVICE:BAUD, e.g. serial:/dev/ttyUSB0:57600)")?;
        if device.is_empty() {
            return Err("no serial device".into());
        }
        let baud: u32 = baud
            .parse()
            .ok()
            .filter(|&b| b > 0)
            .ok_or("the baud rate is not a positive whole number")?;
        Ok(LinkUrl {
            mode: Mode::Serial { baud },
            host: device.to_string(),
            port: 0,
        })
    }

    /// The address in the `mavlink` crate's syntax.
    pub fn to_mavlink(&self) -> String {
        self.to_string()
    }
}

impl fmt::Display for LinkUrl {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let scheme = match self.mode {
            Mode::UdpIn => "udpin",
            Mode::UdpOut => "udpout",
            Mode::TcpOut => "tcpout",
            Mode::Serial { baud } => return write!(f, "serial:{}:{baud}", self.host),
        };
        if self.host.contains(':') {
            write!(f, "{scheme}:[{}]:{}", self.host, self.port)
        } else {
            write!(f, "{scheme}:{}:{}", self.host, self.port)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_the_three_forms_and_mavsdk_spelling() {
        let u = LinkUrl::parse("udpin:127.0.0.1:14550").unwrap();
        assert_eq!(
            (u.mode, u.host.as_str(), u.port),
            (Mode::UdpIn, "127.0.0.1", 14550)
        );
        assert_eq!(
            LinkUrl::parse("udpout://10.0.0.2:14555").unwrap().mode,
            Mode::UdpOut
        );
        let t = LinkUrl::parse("tcpout:localhost:5760").unwrap();
        assert_eq!(t.to_mavlink(), "tcpout:localhost:5760");
    }

    #[test]
    fn parses_serial_devices_and_their_baud() {
        for (text, device, baud) in [
            ("serial:/dev/ttyUSB0:57600", "/dev/ttyUSB0", 57600),
            ("serial:///dev/ttyACM0:921600", "/dev/ttyACM0", 921600),
            ("serial:COM3:115200", "COM3", 115200),
        ] {
            let u = LinkUrl::parse(text).unwrap();
            assert_eq!(
                (u.mode, u.host.as_str()),
                (Mode::Serial { baud }, device),
                "{text}"
            );
            assert_eq!(u.to_mavlink(), format!("serial:{device}:{baud}"));
        }
        for bad in [
            "serial:/dev/ttyUSB0",
            "serial::57600",
            "serial:/dev/ttyUSB0:0",
            "serial:/dev/ttyUSB0:fast",
        ] {
            let e = LinkUrl::parse(bad).unwrap_err();
            assert!(e.to_string().contains("serial:DEVICE:BAUD"), "{e}");
        }
    }

    #[test]
    fn refuses_bad_addresses() {
        for bad in [
            "",
            "127.0.0.1:14550",
            "udpin:127.0.0.1",
            "ftp:a:1",
            "udpout:h:99999",
            "udpout::5",
            "tcpout:h:0",
        ] {
            assert!(LinkUrl::parse(bad).is_err(), "{bad}");
        }
    }
}
