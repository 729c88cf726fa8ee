# HAProxy in front of the sgnav nodes: the address clients use (Service "sgnav", port 8080).
# Requests under /v1/sessions/{id}/ go to the node the id hashes to; the rest round-robin
# (haproxy.cfg). HTTP only: gRPC calls are answered 404 (see deploy/README.md).
# The Service is ClusterIP; to reach it from outside the cluster, put a LoadBalancer
# Service or an ingress (with TLS: the keys travel as bearer tokens) in front of it.
apiVersion: v1
kind: Service
metadata:
  name: sgnav
  labels:
    app.kubernetes.io/name: sgnav
    app.kubernetes.io/component: proxy
spec:
  selector:
    app.kubernetes.io/name: sgnav
    app.kubernetes.io/component: proxy
  ports:
    - name: http
      port: 8080
      targetPort: http
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: sgnav-proxy
  labels:
    app.kubernetes.io/name: sgnav
    app.kubernetes.io/component: proxy
spec:
  # Both replicas hash alike: the ring is built from fixed server ids (haproxy.cfg).
  replicas: 2
  selector:
    matchLabels:
      app.kubernetes.io/name: sgnav
      app.kubernetes.io/component: proxy
  template:
    metadata:
      labels:
        app.kubernetes.io/name: sgnav
        app.kubernetes.io/component: proxy
    spec:
      automountServiceAccountToken: false
      securityContext:
        runAsNonRoot: true
        # The haproxy image's own user (uid and gid 99), given by number so that
        # runAsNonRoot can be checked.
        runAsUser: 99
        runAsGroup: 99
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: haproxy
          image: haproxy:2.6
          env:
            - name: POD_NAMESPACE
              valueFrom:
                fieldRef:
                  fieldPath: metadata.namespace
            # The cluster's DNS domain, for the nodes' names in haproxy.cfg.
            - name: SGNAV_CLUSTER_DOMAIN
              value: cluster.local
          ports:
            - name: http
              containerPort: 8080
          volumeMounts:
            - name: config
              mountPath: /usr/local/etc/haproxy
              readOnly: true
          # /haproxy-health is answered by HAProxy itself (monitor-uri).
          readinessProbe:
            httpGet:
              path: /haproxy-health
              port: http
            periodSeconds: 5
          livenessProbe:
            httpGet:
              path: /haproxy-health
              port: http
            periodSeconds: 10
            failureThreshold: 3
          # sized from: see deploy/README.md "Sizing"
          resources:
            requests:
              cpu: 250m
              memory: 128Mi
            limits:
              memory: 256Mi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
      volumes:
        - name: config
          configMap:
            name: sgnav-proxy-config
