//! The shared memory a frame reaches the worker through: a memfd both processes map. The
//! host grows and fills it; the worker maps it read-only and hands the plugin slices that
//! point straight into the mapping, so the pixels are copied once (into the memfd), never
//! serialised.

use std::io;
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};
use std::ptr::NonNull;

/// The host grows the memory in steps of this much, so that a slightly larger frame (a crop
/// of another size) does not remap every call.
const GROWTH: usize = 4 << 20;

/// A mapping of a memfd.
pub struct SharedMemory {
    fd: OwnedFd,
    mapping: Option<(NonNull<u8>, usize)>,
    writable: bool,
}

// SAFETY: the mapping is owned by this value alone and only reached through `&self`/`&mut
// self`; moving it to another thread moves nothing the kernel cares about.
unsafe impl Send for SharedMemory {}

impl SharedMemory {
    /// A new, empty memfd the host writes frames into. Close-on-exec: the worker gets it as
    /// [`super::protocol::MEMORY_FD`], duplicated there on purpose.
    pub fn create() -> io::Result<SharedMemory> {
        // SAFETY: a C string literal and flags; the result is checked.
        let fd = unsafe { libc::memfd_create(c"trex-frame".as_ptr(), libc::MFD_CLOEXEC) };
        if fd < 0 {
            return Err(io::Error::last_os_error());
        }
        // SAFETY: `fd` was just returned to us and is owned by nobody else.
        let fd = unsafe { OwnedFd::from_raw_fd(fd) };
        Ok(SharedMemory {
            fd,
            mapping: None,
            writable: true,
        })
    }

    /// The worker's view of the memfd it inherited, mapped read-only: a plugin that writes
    /// into its request's pixels faults instead of corrupting the host's next frame.
    pub fn inherited(fd: OwnedFd) -> SharedMemory {
        SharedMemory {
            fd,
            mapping: None,
            writable: false,
        }
    }

    /// The memfd, for the worker's spawn.
    pub fn fd(&self) -> &OwnedFd {
        &self.fd
    }

    /// The mapped size.
    pub fn len(&self) -> usize {
        self.mapping.map_or(0, |(_, len)| len)
    }

    /// True when nothing is mapped yet.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Host side: makes the memfd and the mapping at least `len` bytes.
    pub fn grow_to(&mut self, len: usize) -> io::Result<()> {
        if len <= self.len() {
            return Ok(());
        }
        let size = len.div_ceil(GROWTH) * GROWTH;
        let size_off = libc::off_t::try_from(size).map_err(io::Error::other)?;
        // SAFETY: our own fd; the result is checked.
        if unsafe { libc::ftruncate(self.fd.as_raw_fd(), size_off) } != 0 {
            return Err(io::Error::last_os_error());
        }
        self.map(size)
    }

    /// Worker side: maps `len` bytes (the size the host says the memfd has now), if the
    /// current mapping is smaller. Refuses a length beyond the memfd's actual size: touching
    /// it would be SIGBUS.
    pub fn map_at_least(&mut self, len: usize) -> io::Result<()> {
        if len <= self.len() {
            return Ok(());
        }
        // SAFETY: an all-zero stat is a valid value to be overwritten.
        let mut stat: libc::stat = unsafe { std::mem::zeroed() };
        // SAFETY: our own fd and a valid out pointer; the result is checked.
        if unsafe { libc::fstat(self.fd.as_raw_fd(), &mut stat) } != 0 {
            return Err(io::Error::last_os_error());
        }
        if (stat.st_size as u64) < len as u64 {
            return Err(io::Error::other(format!(
                "the host says the frame memory has {len} bytes, it has {}",
                stat.st_size
            )));
        }
        self.map(len)
    }

    fn map(&mut self, len: usize) -> io::Result<()> {
        self.unmap();
        let protection = if self.writable {
            libc::PROT_READ | libc::PROT_WRITE
        } else {
            libc::PROT_READ
        };
        // SAFETY: a fresh shared mapping of our own fd, at an address the kernel picks; the
        // result is checked before use.
        let address = unsafe {
            libc::mmap(
                std::ptr::null_mut(),
                len,
                protection,
                libc::MAP_SHARED,
                self.fd.as_raw_fd(),
                0,
            )
        };
        if address == libc::MAP_FAILED {
            return Err(io::Error::last_os_error());
        }
        let address = NonNull::new(address.cast::<u8>())
            .ok_or_else(|| io::Error::other("mmap returned a null address"))?;
        self.mapping = Some((address, len));
        Ok(())
    }

    fn unmap(&mut self) {
        if let Some((address, len)) = self.mapping.take() {
            // SAFETY: exactly the mapping `map` made; no slice of it outlives `&self`.
            unsafe { libc::munmap(address.as_ptr().cast(), len) };
        }
    }

    /// The mapped bytes.
    pub fn bytes(&self) -> &[u8] {
        match self.mapping {
            // SAFETY: `len` bytes are mapped at `address` for as long as `self` is borrowed.
            // The other process writes them only while this one waits (the host fills the
            // memory before sending a call, the worker reads it before answering).
            Some((address, len)) => unsafe { std::slice::from_raw_parts(address.as_ptr(), len) },
            None => &[],
        }
    }

    /// The mapped bytes, writable (host side only).
    pub fn bytes_mut(&mut self) -> &mut [u8] {
        match self.mapping {
            // SAFETY: as for `bytes`, and the mapping is writable on the host side.
            Some((address, len)) if self.writable => unsafe {
                std::slice::from_raw_parts_mut(address.as_ptr(), len)
            },
            _ => &mut [],
        }
    }

    /// `len` f32 values at byte `offset` of the mapping, if they lie within it and the
    /// offset is aligned.
    pub fn f32s(&self, offset: usize, len: usize) -> Option<&[f32]> {
        if len == 0 {
            // An empty frame: the plugin's own check refuses it, as in process.
            return Some(&[]);
        }
        let bytes = self
            .bytes()
            .get(offset..offset.checked_add(len.checked_mul(4)?)?)?;
        let start = bytes.as_ptr();
        if !(start as usize).is_multiple_of(std::mem::align_of::<f32>()) {
            return None;
        }
        // SAFETY: in bounds and aligned (checked above); every bit pattern is an f32.
        Some(unsafe { std::slice::from_raw_parts(start.cast::<f32>(), len) })
    }
}

impl Drop for SharedMemory {
    fn drop(&mut self) {
        self.unmap();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn what_the_host_writes_the_worker_reads() {
        let mut host = SharedMemory::create().unwrap();
        host.grow_to(10).unwrap();
        assert!(host.len() >= 10);
        host.bytes_mut()[..4].copy_from_slice(&1.5f32.to_ne_bytes());
        let mut worker = SharedMemory::inherited(host.fd().try_clone().unwrap());
        worker.map_at_least(host.len()).unwrap();
        assert_eq!(worker.f32s(0, 1), Some(&[1.5f32][..]));
        assert_eq!(worker.f32s(1, 1), None, "unaligned");
        assert_eq!(worker.f32s(worker.len(), 1), None, "out of bounds");
        assert!(worker.map_at_least(host.len() + 1).is_err());
    }
}
