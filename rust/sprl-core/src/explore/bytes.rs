//! Rows as bytes and back (pickling): a versioned little-endian layout of
//! every field, the refined twin nested. Reading checks the magic, the
//! version, every length against the rows' shape and that values are finite.
use super::rows::{Instruments, Rows, SampledBy, Simulated, Transient};
use crate::error::{invalid, Result};
use crate::linalg::vech_len;

const MAGIC: &[u8; 8] = b"SPRLROWS";
const VERSION: u64 = 1;

impl Rows {
    /// The rows as bytes ([`Rows::from_bytes`] reads them back).
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut w = Writer(MAGIC.to_vec());
        w.int(VERSION);
        w.rows(self);
        w.0
    }

    /// Rows from [`Rows::to_bytes`]'s bytes, every length and value checked.
    pub fn from_bytes(bytes: &[u8]) -> Result<Rows> {
        if bytes.len() < 16 || &bytes[..8] != MAGIC {
            return Err(invalid("rows bytes", "not sprl rows (no SPRLROWS header)"));
        }
        let mut r = Reader { bytes, at: 8 };
        let version = r.int()?;
        if version != VERSION {
            return Err(invalid("rows bytes", format!("format version {version}; this sprl reads {VERSION}")));
        }
        let rows = r.rows()?;
        if r.at != bytes.len() {
            return Err(invalid("rows bytes", "trailing bytes after the rows"));
        }
        Ok(rows)
    }

    /// The per-row blocks with their widths (for the shape check).
    /// Rows of the pair's moments alone have zero-width quadratic blocks.
    fn blocks(&self) -> [(&'static str, &Vec<f64>, usize); 16] {
        let (n, m) = (self.n, self.m);
        let (nv, nm) = self.quadratic_widths();
        [
            ("dxx", &self.dxx, nv),
            ("ixx", &self.ixx, nv),
            ("ixu", &self.ixu, nm),
            ("ix", &self.ix, n),
            ("iu", &self.iu, m),
            ("jxx", &self.jxx, nv),
            ("jxu", &self.jxu, nm),
            ("jx", &self.jx, n),
            ("ju", &self.ju, m),
            ("j2xx", &self.j2xx, nv),
            ("j2xu", &self.j2xu, nm),
            ("j2x", &self.j2x, n),
            ("j2u", &self.j2u, m),
            ("x", &self.x, n),
            ("u", &self.u, m),
            ("t", &self.t, 1),
        ]
    }
}

struct Writer(Vec<u8>);

impl Writer {
    fn int(&mut self, v: u64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }

    fn num(&mut self, v: f64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }

    fn vec(&mut self, v: &[f64]) {
        self.int(v.len() as u64);
        for &x in v {
            self.num(x);
        }
    }

    fn rows(&mut self, rows: &Rows) {
        self.int(rows.n as u64);
        self.int(rows.m as u64);
        self.num(rows.origin);
        self.num(rows.refined_factor);
        for (_, v, _) in rows.blocks() {
            self.vec(v);
        }
        self.int(rows.instruments.is_some() as u64);
        if let Some(i) = &rows.instruments {
            for v in [&i.ixx, &i.ixu, &i.jxx, &i.jxu, &i.j2xx, &i.j2xu] {
                self.vec(v);
            }
        }
        self.int(rows.sampled.is_some() as u64);
        if let Some(s) = &rows.sampled {
            self.vec(&s.noise);
            self.num(s.ls_bias);
            self.int(s.ramp as u64);
            self.num(s.sample_step);
        }
        self.int(rows.simulated.is_some() as u64);
        if let Some(s) = &rows.simulated {
            self.int((s.integrator == "exponential") as u64);
            self.int(s.substeps as u64);
            self.num(s.spectral_radius);
            self.num(s.transient.duration);
            self.int(s.transient.fine as u64);
        }
        self.int(rows.refined.is_some() as u64);
        if let Some(r) = &rows.refined {
            self.rows(r);
        }
    }
}

struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl Reader<'_> {
    fn word(&mut self) -> Result<[u8; 8]> {
        let end = self.at.checked_add(8).filter(|&e| e <= self.bytes.len());
        let end = end.ok_or_else(|| invalid("rows bytes", "truncated"))?;
        let word = self.bytes[self.at..end].try_into().expect("8 bytes");
        self.at = end;
        Ok(word)
    }

    fn int(&mut self) -> Result<u64> {
        self.word().map(u64::from_le_bytes)
    }

    fn size(&mut self) -> Result<usize> {
        let v = self.int()?;
        usize::try_from(v)
            .ok()
            .filter(|&v| v <= self.bytes.len())
            .ok_or_else(|| invalid("rows bytes", "a size beyond the data"))
    }

    fn flag(&mut self) -> Result<bool> {
        match self.int()? {
            0 => Ok(false),
            1 => Ok(true),
            _ => Err(invalid("rows bytes", "a flag that is neither 0 nor 1")),
        }
    }

    fn num(&mut self) -> Result<f64> {
        self.word().map(f64::from_le_bytes)
    }

    fn vec(&mut self) -> Result<Vec<f64>> {
        let len = self.size()?;
        (0..len).map(|_| self.num()).collect()
    }

    fn rows(&mut self) -> Result<Rows> {
        let (n, m) = (self.size()?, self.size()?);
        let (origin, refined_factor) = (self.num()?, self.num()?);
        let mut v: Vec<Vec<f64>> = (0..16).map(|_| self.vec()).collect::<Result<_>>()?;
        let mut take = || v.remove(0);
        let mut rows = Rows {
            n,
            m,
            origin,
            refined_factor,
            dxx: take(),
            ixx: take(),
            ixu: take(),
            ix: take(),
            iu: take(),
            jxx: take(),
            jxu: take(),
            jx: take(),
            ju: take(),
            j2xx: take(),
            j2xu: take(),
            j2x: take(),
            j2u: take(),
            x: take(),
            u: take(),
            t: take(),
            instruments: None,
            sampled: None,
            simulated: None,
            refined: None,
        };
        if self.flag()? {
            let mut i: Vec<Vec<f64>> = (0..6).map(|_| self.vec()).collect::<Result<_>>()?;
            let mut take = || i.remove(0);
            rows.instruments = Some(Box::new(Instruments {
                ixx: take(),
                ixu: take(),
                jxx: take(),
                jxu: take(),
                j2xx: take(),
                j2xu: take(),
            }));
        }
        if self.flag()? {
            let noise = self.vec()?;
            rows.sampled =
                Some(SampledBy { noise, ls_bias: self.num()?, ramp: self.size()?, sample_step: self.num()? });
        }
        if self.flag()? {
            let integrator = if self.flag()? { "exponential" } else { "rk4" };
            let substeps = self.size()?;
            let spectral_radius = self.num()?;
            let transient = Transient { duration: self.num()?, fine: self.size()? };
            rows.simulated = Some(Simulated { integrator, substeps, spectral_radius, transient });
        }
        if self.flag()? {
            rows.refined = Some(Box::new(self.rows()?));
        }
        check_shapes(&rows)?;
        Ok(rows)
    }
}

fn check_shapes(rows: &Rows) -> Result<()> {
    let count = rows.t.len().checked_sub(1).filter(|&c| c >= 1 && rows.n >= 1 && rows.m >= 1);
    let count = count.ok_or_else(|| invalid("rows bytes", "no rows"))?;
    for (what, v, width) in rows.blocks() {
        let len = if matches!(what, "x" | "u" | "t") { (count + 1) * width } else { count * width };
        if v.len() != len || !v.iter().all(|x| x.is_finite()) {
            return Err(invalid("rows bytes", format!("{what} has {} values, not {len} finite ones", v.len())));
        }
    }
    if let Some(i) = &rows.instruments {
        if !rows.has_quadratic() {
            return Err(invalid("rows bytes", "instruments on rows without the quadratic moments"));
        }
        let (nv, nm) = (vech_len(rows.n), rows.n * rows.m);
        for (v, width) in [(&i.ixx, nv), (&i.ixu, nm), (&i.jxx, nv), (&i.jxu, nm), (&i.j2xx, nv), (&i.j2xu, nm)] {
            if v.len() != count * width {
                return Err(invalid("rows bytes", "instrument blocks of the wrong size"));
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::explore::RowIntegrals;

    fn rows(count: usize, n: usize, m: usize) -> Rows {
        let nv = vech_len(n);
        let fill = |len: usize, s: f64| (0..len).map(|k| s + k as f64 * 0.25).collect::<Vec<f64>>();
        let integrals = RowIntegrals {
            ixx: fill(count * nv, 1.0),
            ixu: fill(count * n * m, 2.0),
            ix: fill(count * n, 3.0),
            iu: fill(count * m, 4.0),
            jxx: fill(count * nv, 5.0),
            jxu: fill(count * n * m, 6.0),
            jx: fill(count * n, 7.0),
            ju: fill(count * m, 8.0),
            j2xx: fill(count * nv, 9.0),
            j2xu: fill(count * n * m, 10.0),
            j2x: fill(count * n, 11.0),
            j2u: fill(count * m, 12.0),
        };
        let t = fill(count + 1, 0.5);
        Rows::from_parts(n, m, t, fill((count + 1) * n, -1.0), fill((count + 1) * m, -2.0), integrals).unwrap()
    }

    /// Every field comes back, the optional parts and the nested twin included; damaged bytes are refused.
    #[test]
    fn rows_round_trip_through_bytes() {
        let mut r = rows(5, 2, 1);
        let nv = vech_len(2);
        r.instruments = Some(Box::new(Instruments {
            ixx: vec![0.5; 5 * nv],
            ixu: vec![0.25; 10],
            jxx: vec![0.125; 5 * nv],
            jxu: vec![1.5; 10],
            j2xx: vec![2.5; 5 * nv],
            j2xu: vec![3.5; 10],
        }));
        r.sampled = Some(SampledBy { noise: vec![1e-3, 2e-3], ls_bias: 0.01, ramp: 3, sample_step: 1e-3 });
        r.simulated = Some(Simulated {
            integrator: "exponential",
            substeps: 4,
            spectral_radius: 12.0,
            transient: Transient { duration: 0.1, fine: 8 },
        });
        r.refined = Some(Box::new(rows(5, 2, 1)));
        let bytes = r.to_bytes();
        assert_eq!(Rows::from_bytes(&bytes).unwrap(), r);
        assert!(Rows::from_bytes(&bytes[..bytes.len() - 3]).is_err());
        assert!(Rows::from_bytes(b"SPRLROWS\x02\0\0\0\0\0\0\0").is_err());
        let mut longer = bytes.clone();
        longer.push(0);
        assert!(Rows::from_bytes(&longer).is_err());
        // Rows of the pair's moments alone come back too; a half-emptied quadratic part is refused.
        let mut pair = rows(5, 2, 1).pair_prefix(4).into_owned();
        pair.refined = Some(Box::new(rows(5, 2, 1).pair_prefix(4).into_owned()));
        assert!(!pair.has_quadratic());
        assert_eq!(Rows::from_bytes(&pair.to_bytes()).unwrap(), pair);
        let mut torn = rows(5, 2, 1);
        torn.dxx.clear();
        assert!(Rows::from_bytes(&torn.to_bytes()).is_err());
    }
}
