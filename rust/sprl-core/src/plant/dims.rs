//! Problem dimensions, fixed at compile time for the small systems where the
//! per-step loop overhead would dominate (the loops unroll and the RK4 stage
//! buffers live in registers), or read at run time (heap buffers).

/// A scratch vector or matrix of one of the problem's sizes.
pub(crate) trait Buf: AsRef<[f64]> + AsMut<[f64]> + Clone {}
impl<T: AsRef<[f64]> + AsMut<[f64]> + Clone> Buf for T {}

/// The sizes n (states) and m (inputs) and buffers of those sizes.
pub(crate) trait Dims: Copy {
    /// Whether n and m are compile-time constants.
    const FIXED: bool;
    /// Length n, length m, n × n and n × m buffers.
    type N: Buf;
    type M: Buf;
    type NN: Buf;
    type NM: Buf;
    fn n(self) -> usize;
    fn m(self) -> usize;
    fn zeros_n(self) -> Self::N;
    fn zeros_m(self) -> Self::M;
    fn zeros_nn(self) -> Self::NN;
    fn zeros_nm(self) -> Self::NM;
}

/// A column-major R × C matrix on the stack.
#[derive(Clone, Copy)]
pub(crate) struct StackMatrix<const R: usize, const C: usize>([[f64; R]; C]);

impl<const R: usize, const C: usize> AsRef<[f64]> for StackMatrix<R, C> {
    #[inline(always)]
    fn as_ref(&self) -> &[f64] {
        self.0.as_flattened()
    }
}

impl<const R: usize, const C: usize> AsMut<[f64]> for StackMatrix<R, C> {
    #[inline(always)]
    fn as_mut(&mut self) -> &mut [f64] {
        self.0.as_flattened_mut()
    }
}

/// Sizes known at compile time.
#[derive(Clone, Copy)]
pub(crate) struct Fixed<const N: usize, const M: usize>;

impl<const N: usize, const M: usize> Dims for Fixed<N, M> {
    const FIXED: bool = true;
    type N = [f64; N];
    type M = [f64; M];
    type NN = StackMatrix<N, N>;
    type NM = StackMatrix<N, M>;
    #[inline(always)]
    fn n(self) -> usize {
        N
    }
    #[inline(always)]
    fn m(self) -> usize {
        M
    }
    #[inline(always)]
    fn zeros_n(self) -> [f64; N] {
        [0.0; N]
    }
    #[inline(always)]
    fn zeros_m(self) -> [f64; M] {
        [0.0; M]
    }
    #[inline(always)]
    fn zeros_nn(self) -> StackMatrix<N, N> {
        StackMatrix([[0.0; N]; N])
    }
    #[inline(always)]
    fn zeros_nm(self) -> StackMatrix<N, M> {
        StackMatrix([[0.0; N]; M])
    }
}

/// Sizes read at run time.
#[derive(Clone, Copy)]
pub(crate) struct Dynamic {
    pub n: usize,
    pub m: usize,
}

impl Dims for Dynamic {
    const FIXED: bool = false;
    type N = Vec<f64>;
    type M = Vec<f64>;
    type NN = Vec<f64>;
    type NM = Vec<f64>;
    #[inline(always)]
    fn n(self) -> usize {
        self.n
    }
    #[inline(always)]
    fn m(self) -> usize {
        self.m
    }
    fn zeros_n(self) -> Vec<f64> {
        vec![0.0; self.n]
    }
    fn zeros_m(self) -> Vec<f64> {
        vec![0.0; self.m]
    }
    fn zeros_nn(self) -> Vec<f64> {
        vec![0.0; self.n * self.n]
    }
    fn zeros_nm(self) -> Vec<f64> {
        vec![0.0; self.n * self.m]
    }
}

/// Runs `$body` with `$d` bound to a [`Dims`] value for `($n, $m)`: a
/// compile-time one for n <= 6 and m <= min(n, 3) (measured: 4x faster RK4
/// collection at n = 6, m = 2 than the run-time loops), a run-time one
/// otherwise. The body is monomorphized once per arm.
macro_rules! with_dims {
    ($n:expr, $m:expr, |$d:ident| $body:expr) => {{
        use $crate::plant::dims::{Dynamic, Fixed};
        match ($n, $m) {
            (1, 1) => {
                let $d = Fixed::<1, 1>;
                $body
            }
            (2, 1) => {
                let $d = Fixed::<2, 1>;
                $body
            }
            (2, 2) => {
                let $d = Fixed::<2, 2>;
                $body
            }
            (3, 1) => {
                let $d = Fixed::<3, 1>;
                $body
            }
            (3, 2) => {
                let $d = Fixed::<3, 2>;
                $body
            }
            (3, 3) => {
                let $d = Fixed::<3, 3>;
                $body
            }
            (4, 1) => {
                let $d = Fixed::<4, 1>;
                $body
            }
            (4, 2) => {
                let $d = Fixed::<4, 2>;
                $body
            }
            (4, 3) => {
                let $d = Fixed::<4, 3>;
                $body
            }
            (5, 1) => {
                let $d = Fixed::<5, 1>;
                $body
            }
            (5, 2) => {
                let $d = Fixed::<5, 2>;
                $body
            }
            (5, 3) => {
                let $d = Fixed::<5, 3>;
                $body
            }
            (6, 1) => {
                let $d = Fixed::<6, 1>;
                $body
            }
            (6, 2) => {
                let $d = Fixed::<6, 2>;
                $body
            }
            (6, 3) => {
                let $d = Fixed::<6, 3>;
                $body
            }
            (n, m) => {
                let $d = Dynamic { n, m };
                $body
            }
        }
    }};
}
pub(crate) use with_dims;
