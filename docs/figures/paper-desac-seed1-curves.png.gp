set terminal pngcairo size 1200,900 font 'Sans,11'
set output 'docs/figures/paper-desac-seed1-curves.png'
set multiplot layout 3,3 title 'Training curves (dashed: curriculum switches)'
set grid
set key top left font ',8'
set xlabel 'updates'
set format x '%.0s%c'
set xtics 200000
set arrow from 200000,graph 0 to 200000,graph 1 nohead dt 2 lc rgb 'gray50'
set arrow from 400000,graph 0 to 400000,graph 1 nohead dt 2 lc rgb 'gray50'
set title 'return (last 100 episodes)'
unset logscale y
set format y '% h'
plot 'docs/figures/paper-desac-seed1-curves.png.0.dat' using 1:2 axes x1y1 with lines lw 1.5 lc 1 title 'DESAC'
set title 'detection rate (last 100)'
unset logscale y
set format y '% h'
plot 'docs/figures/paper-desac-seed1-curves.png.0.dat' using 1:5 axes x1y1 with lines lw 1.5 lc 1 title 'DESAC'
set title 'alpha'
set logscale y
set format y '%g'
plot 'docs/figures/paper-desac-seed1-curves.png.0.dat' using 1:8 axes x1y1 with lines lw 1.5 lc 1 title 'DESAC'
set title 'critic loss'
unset logscale y
set format y '% h'
plot 'docs/figures/paper-desac-seed1-curves.png.0.dat' using 1:11 axes x1y1 with lines lw 1.5 lc 1 title 'DESAC'
set title 'actor loss'
unset logscale y
set format y '% h'
plot 'docs/figures/paper-desac-seed1-curves.png.0.dat' using 1:14 axes x1y1 with lines lw 1.5 lc 1 title 'DESAC'
set title 'epistemic u_e'
set logscale y
set format y '%g'
plot 'docs/figures/paper-desac-seed1-curves.png.0.dat' using 1:17 axes x1y1 with lines lw 1.5 lc 1 title 'DESAC'
set title 'aleatoric u_a'
set logscale y
set format y '%g'
plot 'docs/figures/paper-desac-seed1-curves.png.0.dat' using 1:20 axes x1y1 with lines lw 1.5 lc 1 title 'DESAC'
set title 'eval detection (deterministic; dashed: upper 95%)'
unset logscale y
plot 'docs/figures/paper-desac-seed1-curves.png.0.eval.dat' using 1:2 axes x1y1 with lines lw 1.5 lc 1 title 'DESAC', 'docs/figures/paper-desac-seed1-curves.png.0.eval.dat' using 1:5 with lines dt 2 lc 1 notitle
set title 'eval mean return'
unset logscale y
plot 'docs/figures/paper-desac-seed1-curves.png.0.eval.dat' using 1:8 axes x1y1 with lines lw 1.5 lc 1 title 'DESAC'
unset multiplot
