//! A structural check of a shared library before the dynamic loader maps it.
//!
//! `dlopen` trusts the file: a library cut short (a copy interrupted, cargo rewriting it while
//! a host starts) has program headers that point past its end, and touching those mapped pages
//! kills the whole process with SIGBUS. Reading the headers first and checking that every
//! table and segment lies within the file turns that into an error naming the file. Only the
//! headers are read, never the whole library.

use std::fs::File;
use std::os::unix::fs::FileExt;

/// Why a file cannot be a loadable ELF shared library.
pub(crate) fn check(file: &File, size: u64) -> Result<(), String> {
    let mut ident = [0u8; 16];
    read_at(file, size, 0, &mut ident).map_err(|_| not_elf(size))?;
    if &ident[..4] != b"\x7fELF" {
        return Err(not_elf(size));
    }
    let layout = Layout::of(&ident)?;
    let mut header = vec![0u8; layout.header_len];
    read_at(file, size, 0, &mut header).map_err(|_| truncated("the ELF header", size))?;
    let r = Reader {
        bytes: &header,
        little: layout.little,
    };
    const ET_DYN: u16 = 3;
    if r.u16(16) != ET_DYN {
        return Err(format!(
            "it is an ELF file but not a shared library (type {}); a plugin is built with \
             crate-type = [\"cdylib\"]",
            r.u16(16)
        ));
    }
    let (phoff, shoff) = (layout.word(&r, 28, 32), layout.word(&r, 32, 40));
    let (phentsize, phnum) = (r.u16(layout.at(42, 54)), r.u16(layout.at(44, 56)));
    let (shentsize, shnum) = (r.u16(layout.at(46, 58)), r.u16(layout.at(48, 60)));

    if phentsize < layout.phdr_len || phnum == 0 {
        return Err("its program header table is malformed".into());
    }
    let table = table_len(phoff, phentsize, phnum, size, "the program header table")?;
    let mut phdrs = vec![0u8; table];
    read_at(file, size, phoff, &mut phdrs).map_err(|_| truncated("program headers", size))?;
    for i in 0..usize::from(phnum) {
        let e = &phdrs[i * usize::from(phentsize)..];
        let p = Reader {
            bytes: e,
            little: layout.little,
        };
        let (offset, filesz) = if layout.wide {
            (p.u64(8), p.u64(32))
        } else {
            (u64::from(p.u32(4)), u64::from(p.u32(16)))
        };
        within(offset, filesz, size).map_err(|_| {
            truncated(
                &format!(
                    "segment {i} (bytes {offset}..{})",
                    offset.saturating_add(filesz)
                ),
                size,
            )
        })?;
    }

    // dlopen does not read section headers, but a file that lost them was cut short.
    if shoff != 0 && shnum != 0 {
        if shentsize < layout.shdr_len {
            return Err("its section header table is malformed".into());
        }
        let table = table_len(shoff, shentsize, shnum, size, "the section header table")?;
        let mut shdrs = vec![0u8; table];
        read_at(file, size, shoff, &mut shdrs).map_err(|_| truncated("section headers", size))?;
        const SHT_NOBITS: u32 = 8;
        for i in 0..usize::from(shnum) {
            let s = Reader {
                bytes: &shdrs[i * usize::from(shentsize)..],
                little: layout.little,
            };
            if s.u32(4) == SHT_NOBITS {
                continue;
            }
            let (offset, len) = if layout.wide {
                (s.u64(24), s.u64(32))
            } else {
                (u64::from(s.u32(16)), u64::from(s.u32(20)))
            };
            within(offset, len, size).map_err(|_| truncated(&format!("section {i}"), size))?;
        }
    }
    Ok(())
}

/// Where the fields of the ELF header are for this class and byte order.
struct Layout {
    wide: bool,
    little: bool,
    header_len: usize,
    phdr_len: u16,
    shdr_len: u16,
}

impl Layout {
    fn of(ident: &[u8; 16]) -> Result<Layout, String> {
        let wide = match ident[4] {
            1 => false,
            2 => true,
            class => return Err(format!("its ELF class {class} is unknown")),
        };
        let little = match ident[5] {
            1 => true,
            2 => false,
            order => return Err(format!("its ELF byte order {order} is unknown")),
        };
        Ok(if wide {
            Layout {
                wide,
                little,
                header_len: 64,
                phdr_len: 56,
                shdr_len: 64,
            }
        } else {
            Layout {
                wide,
                little,
                header_len: 52,
                phdr_len: 32,
                shdr_len: 40,
            }
        })
    }

    /// The offset of a field that sits at `narrow` in ELF32 and `wide` in ELF64.
    fn at(&self, narrow: usize, wide: usize) -> usize {
        if self.wide { wide } else { narrow }
    }

    /// An address-sized field (`e_phoff`, `e_shoff`).
    fn word(&self, r: &Reader<'_>, narrow: usize, wide: usize) -> u64 {
        if self.wide {
            r.u64(wide)
        } else {
            u64::from(r.u32(narrow))
        }
    }
}

struct Reader<'a> {
    bytes: &'a [u8],
    little: bool,
}

impl Reader<'_> {
    fn array<const N: usize>(&self, at: usize) -> [u8; N] {
        let mut out = [0u8; N];
        out.copy_from_slice(&self.bytes[at..at + N]);
        out
    }
    fn u16(&self, at: usize) -> u16 {
        let b = self.array::<2>(at);
        if self.little {
            u16::from_le_bytes(b)
        } else {
            u16::from_be_bytes(b)
        }
    }
    fn u32(&self, at: usize) -> u32 {
        let b = self.array::<4>(at);
        if self.little {
            u32::from_le_bytes(b)
        } else {
            u32::from_be_bytes(b)
        }
    }
    fn u64(&self, at: usize) -> u64 {
        let b = self.array::<8>(at);
        if self.little {
            u64::from_le_bytes(b)
        } else {
            u64::from_be_bytes(b)
        }
    }
}

/// The byte length of a header table, if it lies within the file.
fn table_len(offset: u64, entry: u16, count: u16, size: u64, what: &str) -> Result<usize, String> {
    let len = u64::from(entry) * u64::from(count);
    within(offset, len, size).map_err(|_| truncated(what, size))?;
    usize::try_from(len).map_err(|_| format!("{what} is too large"))
}

fn within(offset: u64, len: u64, size: u64) -> Result<(), ()> {
    match offset.checked_add(len) {
        Some(end) if end <= size => Ok(()),
        _ => Err(()),
    }
}

fn read_at(file: &File, size: u64, offset: u64, buf: &mut [u8]) -> Result<(), ()> {
    within(offset, buf.len() as u64, size)?;
    file.read_exact_at(buf, offset).map_err(|_| ())
}

fn not_elf(size: u64) -> String {
    let hint = "a plugin is the .so cargo builds for crate-type = [\"cdylib\"], not an .rlib or \
                another file";
    if size < 16 {
        format!("it is {size} bytes long, too short for a shared library; {hint}")
    } else {
        format!("it is not an ELF file; {hint}")
    }
}

fn truncated(what: &str, size: u64) -> String {
    format!(
        "{what} lies beyond the end of the file ({size} bytes): the library is truncated \
         (cut short while being copied or rebuilt?); rebuild or recopy it"
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    fn check_bytes(bytes: &[u8]) -> Result<(), String> {
        let mut f = tempfile::tempfile().unwrap();
        f.write_all(bytes).unwrap();
        check(&f, bytes.len() as u64)
    }

    #[test]
    fn the_running_test_binary_is_well_formed_but_not_a_library() {
        // The test binary is a real ELF file of this machine: an executable (or, for a
        // position-independent one, a shared object).
        let exe = std::fs::read(std::env::current_exe().unwrap()).unwrap();
        if let Err(e) = check_bytes(&exe) {
            assert!(e.contains("not a shared library"), "{e}");
        }
        for cut in [0, 10, 40, 64, 1000, exe.len() / 2, exe.len() - 1] {
            let e = check_bytes(&exe[..cut]).unwrap_err();
            assert!(
                e.contains("truncated") || e.contains("too short") || e.contains("not an ELF"),
                "cut at {cut}: {e}"
            );
        }
    }

    #[test]
    fn text_and_archives_are_not_elf() {
        let e = check_bytes(b"!<arch>\nnot a library at all, an rlib").unwrap_err();
        assert!(e.contains("not an ELF file") && e.contains("cdylib"), "{e}");
        let e = check_bytes(b"hi").unwrap_err();
        assert!(e.contains("2 bytes long"), "{e}");
    }
}
