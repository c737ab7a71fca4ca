pub mod mlserver;
