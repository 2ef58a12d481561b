//! ROS 2 CDR (XCDR1) encoding, little-endian, for the simulator's ROS logs and for tests:
//! the writing half of `dgkf_reader::cdr` (which decodes, and holds the layout notes).

use dgkf_core::units::NS_PER_S;

/// Little-endian CDR encoder (for the simulator and tests): fields aligned to their own size
/// relative to the end of the 4-byte encapsulation header, as `dgkf_reader::cdr::Cdr` reads them.
#[derive(Debug)]
pub struct CdrWriter {
    buf: Vec<u8>,
}

impl Default for CdrWriter {
    fn default() -> Self {
        CdrWriter {
            buf: vec![0x00, 0x01, 0x00, 0x00],
        }
    }
}

impl CdrWriter {
    fn align(&mut self, k: usize) {
        while !(self.buf.len() - 4).is_multiple_of(k) {
            self.buf.push(0);
        }
    }
    /// f64.
    pub fn f64(&mut self, v: f64) -> &mut Self {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
        self
    }
    /// u32.
    pub fn u32(&mut self, v: u32) -> &mut Self {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
        self
    }
    /// i32.
    pub fn i32(&mut self, v: i32) -> &mut Self {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
        self
    }
    /// u16.
    pub fn u16(&mut self, v: u16) -> &mut Self {
        self.align(2);
        self.buf.extend_from_slice(&v.to_le_bytes());
        self
    }
    /// u8 / i8.
    pub fn u8(&mut self, v: u8) -> &mut Self {
        self.buf.push(v);
        self
    }
    /// String with NUL.
    pub fn string(&mut self, s: &str) -> &mut Self {
        self.u32(s.len() as u32 + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
        self
    }
    /// Header.
    pub fn header(&mut self, stamp_ns: i64, frame: &str) -> &mut Self {
        self.i32(stamp_ns.div_euclid(NS_PER_S) as i32)
            .u32(stamp_ns.rem_euclid(NS_PER_S) as u32)
            .string(frame)
    }
    /// The bytes.
    pub fn finish(&mut self) -> Vec<u8> {
        std::mem::take(&mut self.buf)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use dgkf_reader::cdr::{nav_sat_fix, twist_with_covariance_stamped};

    fn twist_bytes() -> Vec<u8> {
        let mut w = CdrWriter::default();
        w.header(1_700_000_000_250_000_000, "gnss");
        for v in [1.5, -2.0, 0.1, 0.0, 0.0, 0.0] {
            w.f64(v);
        }
        for i in 0..36 {
            w.f64(if i == 0 || i == 7 { 0.0025 } else { 0.0 });
        }
        w.finish()
    }

    #[test]
    fn twist_round_trip_and_truncation() {
        let b = twist_bytes();
        let t = twist_with_covariance_stamped(&b).unwrap();
        assert_eq!(t.stamp_ns, 1_700_000_000_250_000_000);
        assert_eq!(t.linear, [1.5, -2.0, 0.1]);
        assert_eq!(t.covariance[7], 0.0025);
        for cut in 0..b.len() {
            assert!(
                twist_with_covariance_stamped(&b[..cut]).is_err(),
                "cut {cut}"
            );
        }
    }

    #[test]
    fn navsatfix_round_trip() {
        let mut w = CdrWriter::default();
        w.header(5, "gps")
            .u8(2)
            .u16(1)
            .f64(40.1)
            .f64(-105.1)
            .f64(1600.0);
        for _ in 0..9 {
            w.f64(0.01);
        }
        w.u8(2);
        let f = nav_sat_fix(&w.finish()).unwrap();
        assert_eq!(
            (f.status, f.latitude_deg, f.position_covariance_type),
            (2, 40.1, 2)
        );
    }
}
