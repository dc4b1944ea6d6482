set terminal pngcairo size 1200,900 font 'Sans,11'
set output 'docs/figures/fast-five-seeds-curves.png'
set multiplot layout 3,3 title 'Training curves (dashed: curriculum switches)'
set grid
set key top left font ',8'
set xlabel 'updates'
set format x '%.0s%c'
set xtics 10000
set arrow from 12500,graph 0 to 12500,graph 1 nohead dt 2 lc rgb 'gray50'
set arrow from 25000,graph 0 to 25000,graph 1 nohead dt 2 lc rgb 'gray50'
set title 'return (last 100 episodes)'
unset logscale y
set format y '% h'
plot 'docs/figures/fast-five-seeds-curves.png.0.dat' using 1:3:4 axes x1y1 with filledcurves fs transparent solid 0.2 noborder lc 1 notitle, 'docs/figures/fast-five-seeds-curves.png.0.dat' using 1:2 axes x1y1 with lines lw 1.5 lc 1 title 'DESAC (mean of 5; band: min-max)', 'docs/figures/fast-five-seeds-curves.png.1.dat' using 1:3:4 axes x1y1 with filledcurves fs transparent solid 0.2 noborder lc 2 notitle, 'docs/figures/fast-five-seeds-curves.png.1.dat' using 1:2 axes x1y1 with lines lw 1.5 lc 2 title 'SAC (mean of 5; band: min-max)'
set title 'detection rate (last 100)'
unset logscale y
set format y '% h'
plot 'docs/figures/fast-five-seeds-curves.png.0.dat' using 1:6:7 axes x1y1 with filledcurves fs transparent solid 0.2 noborder lc 1 notitle, 'docs/figures/fast-five-seeds-curves.png.0.dat' using 1:5 axes x1y1 with lines lw 1.5 lc 1 title 'DESAC (mean of 5; band: min-max)', 'docs/figures/fast-five-seeds-curves.png.1.dat' using 1:6:7 axes x1y1 with filledcurves fs transparent solid 0.2 noborder lc 2 notitle, 'docs/figures/fast-five-seeds-curves.png.1.dat' using 1:5 axes x1y1 with lines lw 1.5 lc 2 title 'SAC (mean of 5; band: min-max)'
set title 'alpha'
set logscale y
set format y '%g'
plot 'docs/figures/fast-five-seeds-curves.png.0.dat' using 1:9:10 axes x1y1 with filledcurves fs transparent solid 0.2 noborder lc 1 notitle, 'docs/figures/fast-five-seeds-curves.png.0.dat' using 1:8 axes x1y1 with lines lw 1.5 lc 1 title 'DESAC (mean of 5; band: min-max)', 'docs/figures/fast-five-seeds-curves.png.1.dat' using 1:9:10 axes x1y1 with filledcurves fs transparent solid 0.2 noborder lc 2 notitle, 'docs/figures/fast-five-seeds-curves.png.1.dat' using 1:8 axes x1y1 with lines lw 1.5 lc 2 title 'SAC (mean of 5; band: min-max)'
set title 'critic loss (SAC: left axis, DESAC: right)'
unset logscale y
set format y '% h'
set ytics nomirror
set y2tics
set format y2 '% h'
plot 'docs/figures/fast-five-seeds-curves.png.0.dat' using 1:12:13 axes x1y2 with filledcurves fs transparent solid 0.2 noborder lc 1 notitle, 'docs/figures/fast-five-seeds-curves.png.0.dat' using 1:11 axes x1y2 with lines lw 1.5 lc 1 title 'DESAC (mean of 5; band: min-max)', 'docs/figures/fast-five-seeds-curves.png.1.dat' using 1:12:13 axes x1y1 with filledcurves fs transparent solid 0.2 noborder lc 2 notitle, 'docs/figures/fast-five-seeds-curves.png.1.dat' using 1:11 axes x1y1 with lines lw 1.5 lc 2 title 'SAC (mean of 5; band: min-max)'
unset y2tics
set ytics mirror
set title 'actor loss'
unset logscale y
set format y '% h'
plot 'docs/figures/fast-five-seeds-curves.png.0.dat' using 1:15:16 axes x1y1 with filledcurves fs transparent solid 0.2 noborder lc 1 notitle, 'docs/figures/fast-five-seeds-curves.png.0.dat' using 1:14 axes x1y1 with lines lw 1.5 lc 1 title 'DESAC (mean of 5; band: min-max)', 'docs/figures/fast-five-seeds-curves.png.1.dat' using 1:15:16 axes x1y1 with filledcurves fs transparent solid 0.2 noborder lc 2 notitle, 'docs/figures/fast-five-seeds-curves.png.1.dat' using 1:14 axes x1y1 with lines lw 1.5 lc 2 title 'SAC (mean of 5; band: min-max)'
set title 'epistemic u_e'
set logscale y
set format y '%g'
plot 'docs/figures/fast-five-seeds-curves.png.0.dat' using 1:18:19 axes x1y1 with filledcurves fs transparent solid 0.2 noborder lc 1 notitle, 'docs/figures/fast-five-seeds-curves.png.0.dat' using 1:17 axes x1y1 with lines lw 1.5 lc 1 title 'DESAC (mean of 5; band: min-max)'
set title 'aleatoric u_a'
set logscale y
set format y '%g'
plot 'docs/figures/fast-five-seeds-curves.png.0.dat' using 1:21:22 axes x1y1 with filledcurves fs transparent solid 0.2 noborder lc 1 notitle, 'docs/figures/fast-five-seeds-curves.png.0.dat' using 1:20 axes x1y1 with lines lw 1.5 lc 1 title 'DESAC (mean of 5; band: min-max)'
set title 'eval detection (deterministic; dashed: upper 95%)'
unset logscale y
plot 'docs/figures/fast-five-seeds-curves.png.0.eval.dat' using 1:3:4 axes x1y1 with filledcurves fs transparent solid 0.2 noborder lc 1 notitle, 'docs/figures/fast-five-seeds-curves.png.0.eval.dat' using 1:2 axes x1y1 with lines lw 1.5 lc 1 title 'DESAC (mean of 5; band: min-max)', 'docs/figures/fast-five-seeds-curves.png.0.eval.dat' using 1:5 with lines dt 2 lc 1 notitle, 'docs/figures/fast-five-seeds-curves.png.1.eval.dat' using 1:3:4 axes x1y1 with filledcurves fs transparent solid 0.2 noborder lc 2 notitle, 'docs/figures/fast-five-seeds-curves.png.1.eval.dat' using 1:2 axes x1y1 with lines lw 1.5 lc 2 title 'SAC (mean of 5; band: min-max)', 'docs/figures/fast-five-seeds-curves.png.1.eval.dat' using 1:5 with lines dt 2 lc 2 notitle
set title 'eval mean return'
unset logscale y
plot 'docs/figures/fast-five-seeds-curves.png.0.eval.dat' using 1:9:10 axes x1y1 with filledcurves fs transparent solid 0.2 noborder lc 1 notitle, 'docs/figures/fast-five-seeds-curves.png.0.eval.dat' using 1:8 axes x1y1 with lines lw 1.5 lc 1 title 'DESAC (mean of 5; band: min-max)', 'docs/figures/fast-five-seeds-curves.png.1.eval.dat' using 1:9:10 axes x1y1 with filledcurves fs transparent solid 0.2 noborder lc 2 notitle, 'docs/figures/fast-five-seeds-curves.png.1.eval.dat' using 1:8 axes x1y1 with lines lw 1.5 lc 2 title 'SAC (mean of 5; band: min-max)'
unset multiplot
